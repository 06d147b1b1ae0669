"""Scoring a case against the current registry model: match rows with flags.

For each analysed file: the calibrated probability of every enrolled camera, the
open-set decision (``unknown_camera``), the zoom interval of the predicted
camera that the EXIF focal length falls in, and the registry-dependent flags
``exif_model_mismatch``, ``quantization_mismatch`` and ``low_confidence``.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass

from sqlalchemy import delete, select
from sqlalchemy.orm import Session, sessionmaker

from lensprint.plugin.cases import find_case
from lensprint.plugin.errors import LensprintError
from lensprint.plugin.measurements import StoredImage, load_analysed
from lensprint.plugin.registry import consistency
from lensprint.plugin.registry.camera_model import CameraModel, ModelFormatError
from lensprint.plugin.registry.features import build_feature_table, default_kharrazi_names
from lensprint.plugin.registry.names import CameraName, normalise_camera, same_camera
from lensprint.plugin.registry.zoom import ZoomRange
from lensprint.plugin.training import (
    current_model,
    load_reference_set,
    stale_features_reason,
)
from lensprint.schema.database import transaction
from lensprint.schema.evidence import CaseItem
from lensprint.schema.registry import Camera, CameraModelRow, Match, ZoomProfile
from lensprint.worker.analysis.exif_checks import focal_outside_lens
from lensprint.worker.analysis.lensfun_model import fixed_lens_focal_range_mm


@dataclass(frozen=True)
class ScoreSummary:
    """What one scoring run wrote."""

    model_version: str | None
    scored: int
    unknown: int
    flagged: int
    reason: str | None = None


def _exif_camera(image: StoredImage) -> CameraName | None:
    if not image.exif_model:
        return None
    try:
        return normalise_camera(image.exif_make, image.exif_model)
    except ValueError:
        return None


def _zoom_ranges(session: Session, model_id: int) -> dict[int, ZoomRange]:
    by_camera: dict[int, list[ZoomProfile]] = defaultdict(list)
    for profile in session.scalars(select(ZoomProfile).where(ZoomProfile.model_id == model_id)):
        by_camera[profile.camera_id].append(profile)
    ranges = {}
    for camera_id, profiles in by_camera.items():
        profiles.sort(key=lambda p: p.interval)
        if profiles[0].focal_min_mm is not None and profiles[-1].focal_max_mm is not None:
            ranges[camera_id] = ZoomRange(profiles[0].focal_min_mm, profiles[-1].focal_max_mm,
                                          profiles[0].n_intervals)
    return ranges


def _table_sets(session: Session) -> dict[int, set[tuple[tuple[int, ...], ...]]]:
    refs = load_reference_set(session)
    sets: dict[int, set[tuple[tuple[int, ...], ...]]] = defaultdict(set)
    for image, camera_id in zip(refs.images, refs.camera_ids, strict=True):
        if image.quantization_tables:
            sets[camera_id].add(image.quantization_tables)
    return sets


def _camera_name(camera: Camera) -> CameraName:
    return CameraName(camera.make, camera.model, camera.display, camera.unit or None)


def score_case(factory: sessionmaker[Session], case_name: str) -> ScoreSummary:
    """Score every analysed file of ``case_name`` with the current model (rows replace only
    earlier rows of the same model: scores of older models are kept)."""
    with factory() as session:
        case = find_case(session, case_name)
        row: CameraModelRow | None = current_model(session)
        if row is None:
            return ScoreSummary(None, 0, 0, 0, "no trained model: enroll at least two cameras")
        stale = stale_features_reason(row)
        if stale is not None:
            raise LensprintError(stale)
        try:
            model = CameraModel.from_bytes(row.model_blob)
        except ModelFormatError as exc:
            raise LensprintError(f"model {row.version} cannot be loaded ({exc}); "
                                 "retrain with `lensprint enroll`") from None
        images = list(load_analysed(session, select(CaseItem.file_id)
                                    .where(CaseItem.case_id == case.id)).values())
        cameras = {c.id: c for c in session.scalars(select(Camera))}
        label_ids: dict[str, int] = row.summary["label_camera_ids"]
        names = {label: _camera_name(cameras[i]) for label, i in label_ids.items()}
        zooms = _zoom_ranges(session, row.id)
        table_sets = _table_sets(session)
        case_id, model_id, version = case.id, row.id, row.version
    if not images:
        return ScoreSummary(version, 0, 0, 0, "no analysed files in the case")
    # lensfun's database, not ours: looked up outside the session.
    lenses = {label: fixed_lens_focal_range_mm(name.make, name.model)
              for label, name in names.items()}
    table = build_feature_table([i.measurement for i in images], row.feature_set,
                                default_kharrazi_names(), row.zoom_profiles)
    predictions = model.predict(table)
    matches = []
    unknown_count = flagged_count = 0
    for index, image in enumerate(images):
        flags: list[str] = []
        details: dict = {"groups_used": predictions.groups_used[index]}
        label = predictions.predicted[index]
        probability = float(predictions.top_probability[index])
        probability = probability if math.isfinite(probability) else None
        unknown = bool(predictions.unknown[index])
        camera_id = label_ids.get(label) if label is not None and not unknown else None
        if not predictions.scorable[index]:
            details["reason"] = "no feature the model uses could be measured"
        elif unknown:
            flags.append("unknown_camera")
            unknown_count += 1
        elif predictions.low_confidence[index]:
            flags.append("low_confidence")
        probabilities = {} if not predictions.scorable[index] else {
            c: float(p) for c, p in zip(predictions.classes, predictions.probabilities[index],
                                        strict=True)}
        claimed = _exif_camera(image)
        claimed_labels = [] if claimed is None else [
            c for c, name in names.items() if same_camera(claimed, name)]
        claimed_probability = None
        if claimed is not None and predictions.scorable[index]:
            claimed_probability = sum(probabilities.get(c, 0.0) for c in claimed_labels)
        mismatch = consistency.exif_model_mismatch(claimed, list(names.values()), names.get(label),
                                                   probability, rejected_as_unknown=unknown,
                                                   claimed_probability=claimed_probability)
        details["exif_model_check"] = mismatch.reason
        if mismatch.flagged:
            flags.append("exif_model_mismatch")
        reference_sets = None
        if claimed_labels:
            reference_sets = set().union(*(table_sets.get(label_ids[c], set())
                                           for c in claimed_labels))
        quantization = consistency.quantization_mismatch(image.quantization_tables,
                                                         reference_sets)
        details["quantization_check"] = quantization.reason
        if quantization.flagged:
            flags.append("quantization_mismatch")
        # A fixed-lens camera cannot record a focal length its lens does not have:
        # the picture's own EXIF then contradicts the predicted camera (as for a
        # camera that is not enrolled, whose claim no other check can test).
        impossible = focal_outside_lens(image.measurement.focal_length_mm,
                                        lenses.get(label)) if camera_id is not None else None
        if impossible is not None:
            details["predicted_focal_check"] = f"predicted {names[label].display}: {impossible}"
            flags.append("focal_out_of_range")
        zoom = zooms.get(camera_id) if camera_id is not None else None
        interval = zoom.interval_of(image.measurement.focal_length_mm) if zoom else None
        flagged_count += bool(flags)
        distance = float(predictions.distance[index])
        matches.append(Match(
            case_id=case_id, file_id=image.file_id, model_id=model_id,
            predicted_camera_id=camera_id, best_label=label, probability=probability,
            probabilities=probabilities, zoom_interval=interval,
            distance=distance if math.isfinite(distance) else None, flags=flags,
            details=details))
    with transaction(factory) as session:
        session.execute(delete(Match).where(Match.case_id == case_id, Match.model_id == model_id))
        session.add_all(matches)
    return ScoreSummary(version, len(matches), unknown_count, flagged_count)


