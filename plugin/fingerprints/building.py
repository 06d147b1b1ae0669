"""Building or extending an enrolled unit's PRNU fingerprint from its reference images.

Each reference image of the unit is read again (read-only, sha256 re-checked), its
crop residual stored once (float16, compressed) in ``lensprint_prnu_references``,
and a new fingerprint built from every used reference
(``lensprint_prnu_fingerprints``; earlier builds are kept). The first usable
reference fixes the sensor's orientation; a later one of the transposed shape is
turned by the quarter turn (90° or 270°) whose PCE against the fingerprint so far
reaches the match threshold, or refused with both values. A reference of the
sensor's own shape is taken as it is (not turned by 180°). A reference of another
size is refused with its size. Quality: the PCE of each reference against the
fingerprint of the others (left out one at a time).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker, undefer

from lensprint.plugin.enrollment import camera_name_key
from lensprint.plugin.fingerprints import MATCH_THRESHOLD, WEAK_REFERENCE_COUNT
from lensprint.plugin.fingerprints.references import file_residual
from lensprint.plugin.registry.names import CameraName
from lensprint.schema.database import transaction
from lensprint.schema.evidence import EvidenceFile
from lensprint.schema.fingerprints import PrnuFingerprint, PrnuReference
from lensprint.schema.registry import Camera, ReferenceImage
from lensprint.worker.analysis.prnu.blobs import pack, unpack
from lensprint.worker.analysis.prnu.fingerprint import (
    OrientedResidual,
    estimate_fingerprint,
    fingerprint_from_sums,
    fingerprint_sums,
)
from lensprint.worker.analysis.prnu.geometry import SensorCrop
from lensprint.worker.analysis.prnu.pce import (
    FingerprintSpectrum,
    TestStatistic,
    compare,
    exact_pce,
)
from lensprint.worker.analysis.prnu.reference_kind import is_flat_field
from lensprint.worker.analysis.prnu.residual import CropResidual
from lensprint.worker.analysis.versions import PRNU_VERSION


@dataclass(frozen=True)
class FingerprintOutcome:
    """What an enrollment did to a unit's fingerprint.

    Attributes
    ----------
    fingerprint_id : int or None
        The new build, None when no reference was usable.
    n_references, n_flat, n_refused : int
        Used references (of them flat fields) and refused ones.
    sensor : str or None
        ``"WxH"`` of the unit's sensor raster.
    leave_one_out_pce : list of float
        PCE of each used reference against the fingerprint of the others.
    warnings : list of str
        Weak fingerprint, refused references with their reasons.
    """

    fingerprint_id: int | None
    n_references: int
    n_flat: int
    n_refused: int
    sensor: str | None
    leave_one_out_pce: list[float] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


@dataclass(frozen=True, eq=False)
class _UsedReference:
    oriented: OrientedResidual
    flat: bool


def _used_references(session: Session, camera_id: int) -> tuple[SensorCrop | None,
                                                                 list[_UsedReference]]:
    rows = session.scalars(select(PrnuReference).where(
        PrnuReference.camera_id == camera_id, PrnuReference.algorithm_version == PRNU_VERSION,
        PrnuReference.status == "used").order_by(PrnuReference.id)
        .options(undefer(PrnuReference.residual_blob), undefer(PrnuReference.intensity_blob))
    ).all()
    if not rows:
        return None, []
    first = rows[0]
    crop = SensorCrop(first.sensor_rows, first.sensor_cols, first.crop_rows, first.crop_cols)
    used = []
    for row in rows:
        intensity = unpack(row.intensity_blob)
        used.append(_UsedReference(OrientedResidual(unpack(row.residual_blob), intensity,
                                                    np.zeros(intensity.shape, dtype=bool)),
                                   row.kind == "flat"))
    return crop, used


def _as_photo(reference: OrientedResidual, crop: SensorCrop) -> CropResidual:
    return CropResidual(reference.residual, reference.intensity, reference.saturated,
                        crop.sensor_rows, crop.sensor_cols)


def _turns_for_transposed(residual: CropResidual, crop: SensorCrop,
                          used: list[_UsedReference]) -> tuple[int | None, str | None]:
    fingerprint = FingerprintSpectrum.of(estimate_fingerprint(u.oriented for u in used), crop)
    statistic = TestStatistic.of(residual, crop)
    values = {k: exact_pce(statistic, fingerprint, k) for k in (1, 3)}
    best = max(values, key=values.get)
    if values[best] >= MATCH_THRESHOLD:
        return best, None
    return None, ("transposed photo matches the fingerprint in neither quarter turn (PCE "
                  + ", ".join(f"{90 * k}°: {v:.1f}" for k, v in values.items()) + ")")


def _stored_reference(camera_id: int, file_id: int, residual: CropResidual, k: int,
                      crop: SensorCrop) -> PrnuReference:
    oriented = OrientedResidual.turned(residual, k)
    # Saturated pixels are stored with intensity 0: they weigh nothing when reloaded.
    intensity = np.where(oriented.saturated, 0.0, np.clip(np.rint(oriented.intensity), 0, 255))
    return PrnuReference(
        camera_id=camera_id, file_id=file_id, algorithm_version=PRNU_VERSION, status="used",
        kind="flat" if is_flat_field(residual.intensity) else "natural", quarter_turns=k,
        sensor_rows=crop.sensor_rows, sensor_cols=crop.sensor_cols,
        crop_rows=crop.crop_rows, crop_cols=crop.crop_cols,
        residual_blob=pack(oriented.residual, "float16"),
        intensity_blob=pack(intensity, "uint8"),
        saturated_fraction=float(residual.saturated.mean()))


def _add_new_references(factory: sessionmaker[Session], camera_id: int) -> list[str]:
    """Residuals of the unit's reference images not yet stored; returns refusal reasons."""
    with factory() as session:
        seen = set(session.scalars(select(PrnuReference.file_id).where(
            PrnuReference.camera_id == camera_id,
            PrnuReference.algorithm_version == PRNU_VERSION)))
        pending = [row for row in session.execute(
            select(ReferenceImage.file_id, ReferenceImage.source_path, EvidenceFile.sha256)
            .join(EvidenceFile, EvidenceFile.id == ReferenceImage.file_id)
            .where(ReferenceImage.camera_id == camera_id).order_by(ReferenceImage.file_id))
            if row.file_id not in seen]
        crop, used = _used_references(session, camera_id)
    refusals = []
    for file_id, path, sha256 in pending:
        found = file_residual(path, sha256, crop)
        k, reason = 0, found.reason
        if found.residual is not None and crop is not None and 0 not in crop.rotations_for(
                found.residual.photo_rows, found.residual.photo_cols):
            k, reason = _turns_for_transposed(found.residual, crop, used)
        with transaction(factory) as session:
            if reason is not None:
                session.add(PrnuReference(camera_id=camera_id, file_id=file_id,
                                          algorithm_version=PRNU_VERSION, status="refused",
                                          reason=reason))
                refusals.append(f"{path}: {reason}")
                continue
            crop = found.crop
            row = _stored_reference(camera_id, file_id, found.residual, k, crop)
            session.add(row)
        used.append(_UsedReference(OrientedResidual(
            unpack(row.residual_blob), unpack(row.intensity_blob),
            np.zeros((crop.crop_rows, crop.crop_cols), dtype=bool)), row.kind == "flat"))
    return refusals


def leave_one_out_pce(references: list[OrientedResidual], crop: SensorCrop) -> list[float]:
    """PCE of each reference against the fingerprint of all the others."""
    if len(references) < 2:
        return []
    numerator, denominator, _ = fingerprint_sums(references)
    values = []
    for reference in references:
        weight = np.where(reference.saturated, 0.0, reference.intensity)
        others = fingerprint_from_sums(numerator - reference.residual * weight,
                                       denominator - weight * weight)
        found = compare(TestStatistic.of(_as_photo(reference, crop), crop),
                        FingerprintSpectrum.of(others, crop))
        values.append(round(found.pce, 1))
    return values


def build_unit_fingerprint(factory: sessionmaker[Session], name: CameraName) -> FingerprintOutcome:
    """Build or extend the fingerprint of the enrolled unit ``name`` (its ``unit`` set).

    Returns
    -------
    FingerprintOutcome
    """
    if not name.unit:
        raise ValueError("a sensor fingerprint belongs to a unit: name.unit is empty")
    with factory() as session:
        camera_id = session.scalar(select(Camera.id).where(
            Camera.name_key == camera_name_key(name), Camera.unit == name.unit))
    if camera_id is None:
        return FingerprintOutcome(None, 0, 0, 0, None, warnings=["unit not enrolled"])
    refusals = _add_new_references(factory, camera_id)
    with factory() as session:
        crop, used = _used_references(session, camera_id)
        n_refused = len(session.scalars(select(PrnuReference.id).where(
            PrnuReference.camera_id == camera_id, PrnuReference.status == "refused",
            PrnuReference.algorithm_version == PRNU_VERSION)).all())
    warnings = list(refusals)
    if crop is None:
        return FingerprintOutcome(None, 0, 0, n_refused, None,
                                  warnings=[*warnings, "no usable reference image"])
    references = [u.oriented for u in used]
    fingerprint = estimate_fingerprint(references)
    quality = leave_one_out_pce(references, crop)
    n_flat = sum(u.flat for u in used)
    if len(used) < WEAK_REFERENCE_COUNT:
        warnings.append(f"weak fingerprint: {len(used)} reference images (fewer than "
                        f"{WEAK_REFERENCE_COUNT})")
    summary = {"leave_one_out_pce": quality,
               "leave_one_out_median": float(np.median(quality)) if quality else None,
               "leave_one_out_min": min(quality) if quality else None,
               "warnings": warnings}
    with transaction(factory) as session:
        row = PrnuFingerprint(camera_id=camera_id, algorithm_version=PRNU_VERSION,
                              sensor_rows=crop.sensor_rows, sensor_cols=crop.sensor_cols,
                              crop_rows=crop.crop_rows, crop_cols=crop.crop_cols,
                              n_references=len(used), n_flat=n_flat,
                              fingerprint_blob=pack(fingerprint, "float16"), quality=summary)
        session.add(row)
        session.flush()
        fingerprint_id = row.id
    return FingerprintOutcome(fingerprint_id, len(used), n_flat, n_refused, crop.size_text,
                              quality, warnings)
