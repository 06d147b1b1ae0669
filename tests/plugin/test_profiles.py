"""``lensprint profiles`` data: intervals that fall back to the pooled profile say so."""

from __future__ import annotations

from lensprint.plugin.profiles import list_profiles, pooled_intervals
from lensprint.schema.database import make_engine, session_factory
from lensprint.schema.migrate import upgrade_to_head
from lensprint.schema.registry import Camera, CameraModelRow, ZoomProfile


def test_pooled_intervals_are_listed_and_explained(sqlite_url):
    upgrade_to_head(sqlite_url)
    engine = make_engine(sqlite_url)
    try:
        with session_factory(engine)() as session, session.begin():
            camera = Camera(make="Canon", model="Canon PowerShot A80", unit="",
                            display="Canon PowerShot A80", name_key="canon|powershot a80")
            model = CameraModelRow(version="registry-0001-t", feature_set="all",
                                   zoom_profiles=True, feature_names=[], classes=[],
                                   sklearn_version="1", algorithm_version="t", n_images=8,
                                   summary={}, model_blob=b"")
            session.add_all([camera, model])
            session.flush()
            for interval, (n, measured, pooled) in enumerate([(6, 6, False), (2, 1, True)], 1):
                session.add(ZoomProfile(
                    model_id=model.id, camera_id=camera.id, interval=interval, n_intervals=2,
                    focal_min_mm=7.813 + 7.8 * (interval - 1), focal_max_mm=7.813 + 7.8 * interval,
                    n_images=n, n_measured=measured, mean_k1=0.045, mean_k2=-0.01,
                    covariance=[[1e-5, 0.0], [0.0, 1e-6]], pooled=pooled,
                    range_source="lensfun"))
            model_id, camera_id = model.id, camera.id
        with session_factory(engine)() as session:
            reasons = pooled_intervals(session, model_id)
            listed = list_profiles(session)
    finally:
        engine.dispose()
    assert list(reasons) == [(camera_id, 2)]
    assert "1 reference(s) with measured k" in reasons[(camera_id, 2)]
    assert "pooled profile" in reasons[(camera_id, 2)]
    intervals = listed[0]["intervals"]
    assert [i["pooled"] for i in intervals] == [False, True]
    assert {i["range_source"] for i in intervals} == {"lensfun"}
