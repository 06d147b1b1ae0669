"""Scoring a case against the current registry model: match rows with flags.

For each analysed file: the calibrated probability of every enrolled camera, the
open-set decision (``unknown_camera``), the zoom interval of the predicted
camera that the EXIF focal length falls in, and the registry-dependent flags
``exif_model_mismatch``, ``quantization_mismatch``, ``header_mismatch`` and
``low_confidence``.

The JPEG header signature (`registry.header_profiles`, learned from each
camera's references) conditions the picture's probabilities: a camera whose
stable header components the file contradicts gets probability 0, and a file
whose header fits no enrolled camera is ``unknown_camera``.  The picture's own
answer is kept in the match details (``picture_only``) when the header changed it.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass

from sqlalchemy import delete, select
from sqlalchemy.orm import Session, sessionmaker

from lensprint.plugin.cases import find_case
from lensprint.plugin.errors import LensprintError
from lensprint.plugin.measurements import StoredImage, load_analysed
from lensprint.plugin.profiles import pooled_intervals
from lensprint.plugin.registry import consistency
from lensprint.plugin.registry.camera_model import CameraModel, ModelFormatError
from lensprint.plugin.registry.exif_claim import EnrolledNames, unenrolled_claim
from lensprint.plugin.registry.features import build_feature_table, default_kharrazi_names
from lensprint.plugin.registry.header_profiles import (
    HeaderProfile,
    condition_on_header,
    header_check,
    learn_header_profile,
)
from lensprint.plugin.registry.names import CameraName, normalise_camera, same_camera
from lensprint.plugin.registry.openset import DEFAULT_LOW_CONFIDENCE_THRESHOLD, OpenSetVerdict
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


def _reference_headers(session: Session) -> tuple[dict[int, set[tuple[tuple[int, ...], ...]]],
                                                   dict[int, list[dict[str, str] | None]],
                                                   list[CameraName]]:
    """Quantisation table sets and header signatures of each camera's references, and
    the EXIF camera names the references carry."""
    refs = load_reference_set(session)
    sets: dict[int, set[tuple[tuple[int, ...], ...]]] = defaultdict(set)
    signatures: dict[int, list[dict[str, str] | None]] = defaultdict(list)
    exif_names = []
    for image, camera_id in zip(refs.images, refs.camera_ids, strict=True):
        if image.quantization_tables:
            sets[camera_id].add(image.quantization_tables)
        signatures[camera_id].append(image.header_signature)
        name = _exif_camera(image)
        if name is not None:
            exif_names.append(name)
    return sets, signatures, exif_names


@dataclass(frozen=True)
class _Verdict:
    """The attribution of one file after the header evidence."""

    label: str | None
    probability: float | None
    probabilities: dict[str, float]
    unknown: bool
    low_confidence: bool


def _attribute(predictions, index: int, picture: dict[str, float],
               header_checks: dict[str, tuple[consistency.Check, tuple[str, ...]]],
               details: dict, retest: Callable[[str], OpenSetVerdict] | None = None,
               claimed: CameraName | None = None,
               enrolled: EnrolledNames | None = None) -> _Verdict:
    """The picture's closed-set answer conditioned on the header signature: cameras
    whose header profile the file contradicts get probability 0; a file whose
    header fits no enrolled camera, or whose EXIF names a camera (``claimed``)
    that is not among the ``enrolled`` names (see `exif_claim`), is ``unknown_camera``
    (the reasons, in ``details["open_set"]``, name the evidence that rejected it).
    When the header moves the attribution to another camera, the picture's
    open-set test is taken again against that camera (`retest`): the photo must
    fit the camera it is attributed to, not the one its header excluded."""
    label = predictions.predicted[index]
    probability = float(predictions.top_probability[index])
    probability = probability if math.isfinite(probability) else None
    low = bool(predictions.low_confidence[index])
    # Which evidence the open-set verdict rests on, and whether the picture's
    # test could have rejected this photo at all (too few references: then its
    # acceptance says nothing, and only the header stands for the open set).
    details["open_set_basis"] = open_set_basis(predictions.group_p[index], bool(header_checks),
                                               claimed is not None)
    can_reject = predictions.open_set_can_reject
    unknown = _record_picture_verdict(
        details, bool(predictions.unknown[index]), predictions.open_set_p[index],
        predictions.group_p[index], predictions.open_set_reason[index],
        bool(can_reject[index]) if can_reject is not None else None)
    probabilities = picture
    if picture:
        header = condition_on_header(picture, header_checks)
        if header.excluded:
            details["header_excluded"] = {c: list(d) for c, d in header.excluded.items()}
        if header.fits_none:
            unknown = True
            details["open_set"] = "header signature fits no enrolled camera"
        elif header.excluded:
            details["picture_only"] = {"camera": label, "probability": probability}
            probabilities = header.probabilities
            moved = max(probabilities, key=probabilities.get)
            if moved != label and retest is not None:
                again = retest(moved)
                unknown = _record_picture_verdict(
                    details, bool(again.rejected[0]), again.p_value[0], again.group_p[0],
                    again.reason[0], bool(again.can_reject[0]))
            label = moved
            probability = probabilities[label]
            low = probability < DEFAULT_LOW_CONFIDENCE_THRESHOLD
    unenrolled = unenrolled_claim(claimed, enrolled) if enrolled is not None else None
    if picture and unenrolled is not None:
        details["exif_claim"] = unenrolled
        details.setdefault("picture_only", {"camera": label, "probability": probability})
        details["open_set"] = "; ".join(filter(None, (details.get("open_set") if unknown
                                                      else None, unenrolled)))
        unknown = True
    return _Verdict(label, probability, probabilities, unknown, low)


def _record_picture_verdict(details: dict, rejected: bool, p_value: float,
                            group_p: dict[str, float], reason: str | None,
                            can_reject: bool | None) -> bool:
    """Record the picture's open-set verdict (against the predicted camera, or again
    against the header's) in ``details``, replacing an earlier one; return
    ``rejected``."""
    details["picture_rejected"] = rejected
    for key in ("open_set_p", "open_set_group_p", "open_set"):
        details.pop(key, None)
    if group_p:
        details["open_set_p"] = _finite(p_value)
        details["open_set_group_p"] = group_p
    details["picture_can_reject"] = can_reject
    if rejected:
        details["open_set"] = f"picture: {reason}"
    return rejected


def open_set_basis(group_p: dict[str, float], header_checked: bool,
                   claim_tested: bool = False) -> list[str]:
    """The evidence an open-set verdict rests on: the header signature when
    enrolled cameras' header profiles were checked, then each picture group
    that was tested (``distortion`` only when k was measured), then the EXIF
    camera claim when the file names a camera (tested against the enrolled names)."""
    return ((["header signature"] if header_checked else []) + sorted(group_p)
            + (["EXIF camera claim"] if claim_tested else []))


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _quantization_check(image: StoredImage, claimed: CameraName | None,
                        claimed_labels: list[str], label_ids: dict[str, int],
                        table_sets: dict[int, set], profiles: dict[str, HeaderProfile | None]
                        ) -> consistency.Check:
    reference_sets = None
    if claimed_labels:
        reference_sets = set().union(*(table_sets.get(label_ids[c], set())
                                       for c in claimed_labels))
    quantization = consistency.quantization_mismatch(image.quantization_tables, reference_sets)
    if quantization.flagged and _tables_vary(claimed_labels, profiles):
        # Nikon bodies and many phones adapt their tables to each photo: then an
        # unseen table set is what the camera does, not evidence against it.
        return consistency.Check(
            consistency.CheckStatus.NOT_APPLICABLE,
            f"{claimed.display}'s quantisation tables vary between its references")
    return quantization


def _claim_checks(claimed: CameraName | None, claimed_labels: list[str],
                  names: dict[str, CameraName], picture: dict[str, float],
                  picture_label: str | None, picture_unknown: bool,
                  header_checks: dict[str, tuple[consistency.Check, tuple[str, ...]]],
                  quantization: consistency.Check
                  ) -> tuple[consistency.Check, consistency.Check, consistency.Check]:
    """(exif_model_mismatch, quantization_mismatch, header_mismatch) checks of the
    EXIF claim: the picture's closed-set answer and the file's encoding."""
    claimed_probability = None
    if claimed is not None and picture:
        claimed_probability = sum(picture.get(c, 0.0) for c in claimed_labels)
    by_picture = consistency.exif_model_mismatch(
        claimed, list(names.values()), names.get(picture_label), picture.get(picture_label),
        rejected_as_unknown=picture_unknown, claimed_probability=claimed_probability)
    header = _claimed_header(claimed, claimed_labels, header_checks)
    mismatch = consistency.exif_claim_contradicted(by_picture, (header, quantization),
                                                   claimed_probability)
    return mismatch, quantization, header


def _claimed_header(claimed: CameraName | None, claimed_labels: list[str],
                    checks: dict[str, tuple[consistency.Check, tuple[str, ...]]]
                    ) -> consistency.Check:
    """The header check of the EXIF-claimed camera (any enrolled unit of it fitting
    is a fit); "not enrolled" is kept apart from "mismatch"."""
    if claimed is None:
        return consistency.Check(consistency.CheckStatus.NOT_APPLICABLE, "no EXIF camera")
    if not claimed_labels:
        return consistency.Check(consistency.CheckStatus.NOT_APPLICABLE,
                                 f"{claimed.display} is not enrolled")
    results = [checks[c][0] for c in claimed_labels]
    for status in (consistency.CheckStatus.CONSISTENT, consistency.CheckStatus.INCONSISTENT):
        for result in results:
            if result.status is status:
                return result
    return results[0]


def _tables_vary(labels: list[str], profiles: dict[str, HeaderProfile | None]) -> bool:
    """Whether the quantisation tables of every one of `labels` vary between its
    references (a header-profile component that is not stable)."""
    found = [profiles.get(c) for c in labels]
    return bool(found) and all(p is not None and "quantization" in p.unstable for p in found)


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
        pooled = pooled_intervals(session, row.id)  # issue 17z: sparse intervals, said so
        table_sets, reference_signatures, reference_names = _reference_headers(session)
        case_id, model_id, version = case.id, row.id, row.version
    if not images:
        return ScoreSummary(version, 0, 0, 0, "no analysed files in the case")
    # lensfun's database, not ours: looked up outside the session.
    lenses = {label: fixed_lens_focal_range_mm(name.make, name.model)
              for label, name in names.items()}
    table = build_feature_table([i.measurement for i in images], row.feature_set,
                                default_kharrazi_names(), row.zoom_profiles)
    predictions = model.predict(table)
    header_profiles = {label: learn_header_profile(reference_signatures.get(i, []))
                       for label, i in label_ids.items()}
    enrolled_names = EnrolledNames([*names.values(), *reference_names])
    matches = []
    unknown_count = flagged_count = 0
    for index, image in enumerate(images):
        flags: list[str] = []
        details: dict = {"groups_used": predictions.groups_used[index]}
        picture = {} if not predictions.scorable[index] else {
            c: float(p) for c, p in zip(predictions.classes, predictions.probabilities[index],
                                        strict=True)}
        header_checks = {c: header_check(image.header_signature, header_profiles.get(c),
                                         names[c].display) for c in names}
        claimed = _exif_camera(image)
        verdict = _attribute(
            predictions, index, picture, header_checks, details,
            lambda camera, i=index: model.open_set.evaluate(
                table.values[[i]], [camera], table.rows([i])),
            claimed, enrolled_names)
        label, probability = verdict.label, verdict.probability
        probabilities = verdict.probabilities
        camera_id = label_ids.get(label) if label is not None and not verdict.unknown else None
        if not predictions.scorable[index]:
            details["reason"] = "no feature the model uses could be measured"
        elif verdict.unknown:
            flags.append("unknown_camera")
            unknown_count += 1
        elif verdict.low_confidence:
            flags.append("low_confidence")
        claimed_labels = [] if claimed is None else [
            c for c, name in names.items() if same_camera(claimed, name)]
        claim_checks = _claim_checks(
            claimed, claimed_labels, names, picture, predictions.predicted[index],
            bool(predictions.unknown[index]), header_checks,
            _quantization_check(image, claimed, claimed_labels, label_ids, table_sets,
                                header_profiles))
        for flag, check, key in zip(("exif_model_mismatch", "quantization_mismatch",
                                     "header_mismatch"), claim_checks,
                                    ("exif_model_check", "quantization_check", "header_check"),
                                    strict=True):
            details[key] = check.reason
            if check.flagged:
                flags.append(flag)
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
        if (camera_id, interval) in pooled:
            details["zoom_profile_pooled"] = pooled[(camera_id, interval)]
        flagged_count += bool(flags)
        matches.append(Match(
            case_id=case_id, file_id=image.file_id, model_id=model_id,
            predicted_camera_id=camera_id, best_label=label, probability=probability,
            probabilities=probabilities, zoom_interval=interval,
            distance=None, flags=flags,
            details=details))
    with transaction(factory) as session:
        session.execute(delete(Match).where(Match.case_id == case_id, Match.model_id == model_id))
        session.add_all(matches)
    return ScoreSummary(version, len(matches), unknown_count, flagged_count)


