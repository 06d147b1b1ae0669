"""What the picture alone says (no header signature, no EXIF): the feature-table
path of the registry, on photos already analysed into a bench database.

Used by ``bench/identify_real.py`` for realdev and its simulated set:

- ``splits``: R seeded splits with ``refs`` references per camera; per feature set
  the closed-set accuracy of the picture's top camera, its share rejected as
  ``unknown_camera`` (a known camera's photo: false rejection; also apart for
  the photos the closed set attributes rightly, which alpha bounds, and wrongly,
  whose rejection spares a wrong attribution), and the
  reliability diagram with its expected calibration error (ECE, Naeini, Cooper &
  Hauskrecht 2015: the bin-size-weighted mean gap between stated probability and
  accuracy) of the stated top probability;
- ``open_set``: each camera left out in turn (`rejection_evaluation`): strangers
  rejected and known photos rejected, picture evidence alone;
- ``fusion``: whether ``all`` is at least the best single group, per set.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
from sqlalchemy import select

from lensprint.plugin.cases import find_case
from lensprint.plugin.measurements import load_analysed
from lensprint.plugin.registry.calibration import reliability_diagram
from lensprint.plugin.registry.classifier import train_camera_model
from lensprint.plugin.registry.features import (
    ImageMeasurement,
    build_feature_table,
    default_kharrazi_names,
)
from lensprint.plugin.registry.protocol import split_per_camera
from lensprint.plugin.registry.rejection_evaluation import leave_one_camera_out
from lensprint.plugin.training import reference_sessions
from lensprint.schema.database import make_engine, session_factory
from lensprint.schema.evidence import CaseItem

FEATURE_SETS = ("kharrazi", "distortion", "all")


def load_pool(db: Path, photos: dict[str, list[Path]], case_name: str = "pool"
              ) -> tuple[list[ImageMeasurement], np.ndarray, np.ndarray | None]:
    """Measurements of `photos` (camera -> files) as analysed in `db`'s case, their
    cameras, and their shooting sessions as training would take them
    (`training.reference_sessions`; None when that is off)."""
    camera_of = {str(p.resolve()): c for c, files in photos.items() for p in files}
    engine = make_engine(f"sqlite:///{db}")
    try:
        with session_factory(engine)() as session:
            case = find_case(session, case_name)
            ids = select(CaseItem.file_id).where(CaseItem.case_id == case.id)
            paths = dict(session.execute(select(CaseItem.file_id, CaseItem.source_path)
                                         .where(CaseItem.case_id == case.id)).all())
            analysed = load_analysed(session, ids)
            measurements, labels, file_ids = [], [], []
            for file_id, image in sorted(analysed.items()):
                camera = camera_of.get(str(Path(paths[file_id]).resolve()))
                if camera is not None:
                    measurements.append(image.measurement)
                    labels.append(camera)
                    file_ids.append(file_id)
            sessions = reference_sessions(session, file_ids, labels)
    finally:
        engine.dispose()
    return (measurements, np.asarray(labels),
            None if sessions is None else np.asarray(sessions))


def _split_figures(measurements, labels, sessions, feature_set: str, refs: int,
                   repeats: int, seed: int) -> dict:
    table = build_feature_table(measurements, feature_set, default_kharrazi_names())
    classes = sorted(set(labels.tolist()))
    rng = np.random.default_rng(seed)
    stated, correct, rejected, per_camera, truths = [], [], [], [], []
    for repeat in range(repeats):
        train, test = split_per_camera(labels, classes, refs, rng)
        model = train_camera_model(table.rows(train), labels[train], seed=seed + repeat,
                                   cross_validated_summary=False,
                                   sessions=None if sessions is None else sessions[train])
        predictions = model.predict(table.rows(test))
        scorable = predictions.scorable
        truth = labels[test]
        hits = np.array([p == t for p, t in zip(predictions.predicted, truth, strict=True)])
        per_camera.append(np.mean([hits[truth == c].mean() for c in classes]))
        stated.append(predictions.top_probability[scorable])
        correct.append(hits[scorable])
        rejected.append(predictions.unknown[scorable])
        truths.append(truth[scorable])
    stated_all, correct_all = np.concatenate(stated), np.concatenate(correct)
    rejected_all, truth_all = np.concatenate(rejected), np.concatenate(truths)
    return {"accuracy": float(np.mean(per_camera)),
            "known_rejected": float(rejected_all.mean()),
            # A known photo the closed set attributes to the wrong camera and the
            # open set then rejects is spared a wrong attribution: apart from the
            # correctly attributed ones, which alpha bounds.
            "known_rejected_when_correct": _mean_or_none(rejected_all[correct_all]),
            "known_rejected_when_wrong": _mean_or_none(rejected_all[~correct_all]),
            # alpha bounds the rate over the enrolled cameras (the conformal
            # references are pooled), not each camera's: `openset`.
            "known_rejected_by_camera": {c: _mean_or_none(rejected_all[truth_all == c])
                                         for c in classes},
            "reliability": reliability_diagram(stated_all, correct_all)}


def _mean_or_none(values: np.ndarray) -> float | None:
    return float(values.mean()) if values.size else None


def picture_figures(measurements, labels, sessions, refs: int, repeats: int, seed: int
                    ) -> dict:
    """All picture-only figures of one set (see the module docstring); `sessions`
    (None: off) as `classifier.train_camera_model` takes them."""
    out: dict = {"splits": {}, "open_set": {}}
    for feature_set in FEATURE_SETS:
        figures = _split_figures(measurements, labels, sessions, feature_set, refs, repeats,
                                 seed)
        out["splits"][feature_set] = figures
        table = build_feature_table(measurements, feature_set, default_kharrazi_names())
        loco = leave_one_camera_out(table, labels, train_per_camera=refs, seed=seed,
                                    sessions=sessions)
        out["open_set"][feature_set] = asdict(loco)
        print(f"    picture {feature_set:10s}: accuracy {100 * figures['accuracy']:.1f} %, "
              f"ECE {figures['reliability']['ece']:.3f}, strangers rejected "
              f"{100 * loco.rejection_rate:.1f} %, known rejected "
              f"{100 * loco.false_rejection_rate:.1f} %", flush=True)
    singles = {fs: out["splits"][fs]["accuracy"] for fs in ("kharrazi", "distortion")}
    out["fusion"] = {"all": out["splits"]["all"]["accuracy"],
                     "best_single": max(singles.values()),
                     "best_single_group": max(singles, key=singles.get),
                     "all_at_least_best_single":
                         out["splits"]["all"]["accuracy"] >= max(singles.values())}
    return out
