"""Zoom profile rows built at training, and the refusal of models of another format."""

from __future__ import annotations

import numpy as np

from lensprint.plugin.measurements import StoredImage
from lensprint.plugin.registry.features import ImageMeasurement
from lensprint.plugin.training import (
    REGISTRY_FORMAT,
    ReferenceSet,
    _lens_ranges,
    _profiles,
    stale_features_reason,
)
from lensprint.schema.registry import Camera, CameraModelRow
from lensprint.worker.analysis.versions import ANALYSIS_VERSION


def _image(file_id: int, focal: float | None, k: tuple[float, float] | None) -> StoredImage:
    measurement = ImageMeasurement(k1=k[0] if k else None, k2=k[1] if k else None,
                                   focal_length_mm=focal)
    return StoredImage(file_id, f"{file_id:064x}", measurement, None, None, 640, 480, None)


def _references() -> ReferenceSet:
    rng = np.random.default_rng(5)
    # Canon PowerShot A80 (lensfun: 7.813-23.406 mm): 6 wide shots, 2 at 11.5 mm.
    a80 = [_image(i, 7.8, (float(rng.normal(0.048, 0.002)), -0.01)) for i in range(6)]
    a80 += [_image(10 + i, 11.5, (0.03, -0.005)) for i in range(2)]
    # Samsung SM-G980F, unknown to lensfun, one focal length; one photo without lines.
    s20 = [_image(20 + i, 5.4, (-0.05, 0.04)) for i in range(4)] + [_image(30, 5.4, None)]
    cameras = {1: Camera(id=1, make="Canon", model="Canon PowerShot A80", unit=""),
               2: Camera(id=2, make="samsung", model="SM-G980F", unit="")}
    return ReferenceSet(a80 + s20, [1] * len(a80) + [2] * len(s20), cameras)


def test_profiles_follow_lensfun_and_pool_sparse_intervals():
    refs = _references()
    rows = _profiles(refs, 5, _lens_ranges(refs))
    a80 = [r for r in rows if r.camera_id == 1]
    assert [r.interval for r in a80] == [1, 2, 3, 4, 5]
    assert all(r.range_source == "lensfun" and r.n_intervals == 5 for r in a80)
    assert a80[0].focal_min_mm == 7.8 and abs(a80[-1].focal_max_mm - 23.406) < 1e-3
    assert [r.n_images for r in a80] == [6, 2, 0, 0, 0]
    assert [r.pooled for r in a80] == [False, True, True, True, True]
    # The pooled intervals carry all 8 measured references' statistics.
    assert abs(a80[1].mean_k1 - 0.03) > 1e-3
    assert a80[2].mean_k1 == a80[1].mean_k1 and a80[2].covariance is not None
    s20 = [r for r in rows if r.camera_id == 2]
    assert len(s20) == 1 and s20[0].range_source == "enrollment" and not s20[0].pooled
    assert (s20[0].n_images, s20[0].n_measured) == (5, 4)


def _row(summary: dict) -> CameraModelRow:
    return CameraModelRow(version="registry-0001-x", feature_set="all", zoom_profiles=True,
                          algorithm_version=ANALYSIS_VERSION, summary=summary)


def test_a_model_of_another_registry_format_is_refused_with_what_to_do():
    reason = stale_features_reason(_row({"seed": 0}))
    assert reason is not None and "re-enroll or retrain" in reason
    assert "registry format 1" in reason
    assert stale_features_reason(_row({"registry_format": REGISTRY_FORMAT})) is None


def test_reference_sessions_come_from_the_stored_exif_capture_times(tmp_path, monkeypatch):
    from lensprint.plugin import api, training
    from lensprint.schema.database import make_engine, session_factory, transaction
    from lensprint.schema.evidence import EvidenceFile
    from lensprint.schema.measurements import ExifRecordRow
    from lensprint.worker.analysis.versions import EXIF_VERSION

    url = f"sqlite:///{tmp_path / 'r.db'}"
    api.init_database(url)
    engine = make_engine(url)
    factory = session_factory(engine)
    times = ["2011:05:02 17:30:07", "2011:05:02 17:31:00", "2014:09:05 10:24:43", None]
    with transaction(factory) as session:
        for i, t in enumerate(times):
            session.add(EvidenceFile(id=i + 1, sha256=f"{i:064x}", size_bytes=1,
                                     first_path=f"/x/{i}.jpg"))
            session.flush()
            session.add(ExifRecordRow(file_id=i + 1, algorithm_version=EXIF_VERSION,
                                      present=True, datetime_original=t, summary={}, tags={}))
    try:
        with factory() as session:
            monkeypatch.setattr(training, "SESSION_GAP_MINUTES", 60.0)
            labels = ["d60"] * 4 + ["other"]
            s = training.reference_sessions(session, [1, 2, 3, 4, 99], labels)
            assert s[0] == s[1] and len({s[1], s[2], s[3], s[4]}) == 4
            monkeypatch.setattr(training, "SESSION_GAP_MINUTES", None)
            assert training.reference_sessions(session, [1, 2], ["d60"] * 2) is None
    finally:
        engine.dispose()
