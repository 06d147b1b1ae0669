"""Product-path attribution runs shared by the identify benches.

A *scenario* enrolls some cameras' reference photos (``api.enroll``, the real
command's path), ingests a case (genuine and forged photos) and reads back every
match row: the whole pipeline, header signature and open-set decision included,
not the feature-table protocol alone.  Each scenario works in its own copy of a
database in which every photo was analysed once, so no photo is analysed twice.

Forgers (a forged photo is a copy of a genuine one whose EXIF claims another
enrolled camera):

- ``piexif``: ``plugin.demo.forge_exif``, piexif re-writes the whole EXIF block
  (tag order, maker-note offsets), as a careless forger's tool does;
- ``in_place``: ``plugin.simulate.forgery.forge_in_place``, the Make and Model
  strings overwritten byte for byte, the structure left as the camera wrote it
  (the careful forger).  Claims longer than the strings' space are not forged.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from sqlalchemy import func, select

from lensprint.plugin import api
from lensprint.plugin.cases import find_case
from lensprint.plugin.demo import forge_exif
from lensprint.plugin.scoring import score_case
from lensprint.plugin.simulate.forgery import forge_in_place
from lensprint.plugin.training import train_registry
from lensprint.schema.database import make_engine, session_factory
from lensprint.schema.evidence import CaseItem
from lensprint.schema.registry import Match

FORGED_FLAGS = ("exif_model_mismatch", "quantization_mismatch", "header_mismatch",
                "lensfun_inconsistent", "focal_out_of_range")
GENUINE_FLAGS = (*FORGED_FLAGS, "unknown_camera")
RELIABILITY_BINS = (0.0, 0.2, 0.4, 0.6, 0.8, 0.9, 1.0001)


def forge(source: Path, target: Path, make: str, model: str, forger: str) -> bool:
    """Write a forged copy with `forger` (``piexif`` or ``in_place``)."""
    if forger == "piexif":
        forge_exif(source, target, make, model)
        return True
    return forge_in_place(source, target, make, model)


@dataclass(frozen=True)
class Row:
    """One scored file of a scenario."""

    path: str
    predicted: str | None
    best_label: str | None
    probability: float | None
    flags: tuple[str, ...]
    picture_only: str | None
    details: dict


def _rows(url: str, case_name: str) -> list[Row]:
    engine = make_engine(url)
    try:
        factory = session_factory(engine)
        with factory() as session:
            case = find_case(session, case_name)
            model_id = session.scalar(select(func.max(Match.model_id))
                                      .where(Match.case_id == case.id))
            found = session.execute(
                select(Match, CaseItem.source_path)
                .join(CaseItem, (CaseItem.file_id == Match.file_id)
                      & (CaseItem.case_id == Match.case_id))
                .where(Match.case_id == case.id, Match.model_id == model_id)).all()
            out = []
            for match, path in found:
                unknown = "unknown_camera" in match.flags
                details = dict(match.details or {})
                picture = details.get("picture_only", {}).get("camera", match.best_label)
                out.append(Row(path, None if unknown else match.best_label, match.best_label,
                               match.probability, tuple(match.flags), picture, details))
            return out
    finally:
        engine.dispose()


def retrain_and_score(url: str, case_name: str, feature_set: str) -> list[Row]:
    """Train a new model with `feature_set` on the enrolled references and re-score."""
    engine = make_engine(url)
    try:
        factory = session_factory(engine)
        train_registry(factory, feature_set=feature_set)
        score_case(factory, case_name)
    finally:
        engine.dispose()
    return _rows(url, case_name)


def run_scenario(base_db: Path, db: Path, references: dict[str, list[Path]],
                 case_files: list[Path], feature_sets: tuple[str, ...],
                 processes: int = 2) -> dict[str, list[Row]]:
    """Enroll `references` (camera name -> photos) in a copy of `base_db`, ingest
    `case_files`, and score them with a model of each of `feature_sets`.

    Returns
    -------
    dict
        Feature set -> scored rows (the last model of that feature set).
    """
    db.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(base_db, db)
    url = f"sqlite:///{db}"
    for camera, files in references.items():
        api.enroll(files, camera, database_url=url, processes=processes)
    case_name = "case"
    api.ingest(case_files, case_name, database_url=url, processes=processes)
    return {fs: retrain_and_score(url, case_name, fs) for fs in feature_sets}


def rate(rows: list[Row], flags: tuple[str, ...]) -> float | None:
    """Share of `rows` with any of `flags` (None for no rows)."""
    if not rows:
        return None
    return float(np.mean([any(f in r.flags for f in flags) for r in rows]))


def reliability(pairs: list[tuple[float, bool]]) -> list[dict]:
    """Reliability diagram: per probability bin, mean stated probability and the
    share that was correct (DeGroot & Fienberg 1983)."""
    out = []
    edges = RELIABILITY_BINS
    for low, high in zip(edges[:-1], edges[1:], strict=True):
        inside = [(p, c) for p, c in pairs if low <= p < high]
        if inside:
            out.append({"bin": [low, min(high, 1.0)], "n": len(inside),
                        "mean_probability": float(np.mean([p for p, _ in inside])),
                        "accuracy": float(np.mean([c for _, c in inside]))})
    return out
