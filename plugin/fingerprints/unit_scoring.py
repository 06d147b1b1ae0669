"""Scoring a case's photos against every enrolled unit's sensor fingerprint.

A photo is compared only with the units whose sensor has its size (in either
orientation).  The analysis job takes those comparisons with the fingerprints
current when it runs (:mod:`lensprint.worker.unit_comparisons`, in the worker
processes); scoring reads them, and reads the file again (read-only, sha256
re-checked) to compute its crop residual itself only for a unit enrolled or
extended after the analysis. A photo
of no enrolled sensor size is recorded as ``not_comparable`` with its size: a
missing comparison is never shown as a low PCE. The match is the unit of highest
PCE at or above :data:`~lensprint.plugin.fingerprints.MATCH_THRESHOLD`; a match to
a unit of another model than the photo's EXIF names raises ``exif_model_mismatch``.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

from sqlalchemy import delete, select
from sqlalchemy.orm import Session, sessionmaker

from lensprint.plugin.cases import find_case
from lensprint.plugin.fingerprints import MATCH_THRESHOLD
from lensprint.plugin.fingerprints.references import file_residual
from lensprint.plugin.fingerprints.stored import newest_fingerprints
from lensprint.plugin.measurements import load_analysed
from lensprint.plugin.registry.names import CameraName, normalise_camera, same_camera
from lensprint.schema.database import transaction
from lensprint.schema.evidence import CaseItem
from lensprint.schema.fingerprints import FingerprintPce, UnitMatch
from lensprint.schema.registry import Camera
from lensprint.worker.analysis.prnu.blobs import unpack
from lensprint.worker.analysis.prnu.geometry import SensorCrop
from lensprint.worker.analysis.prnu.pce import (
    FingerprintSpectrum,
    TestStatistic,
    UnitComparison,
    compare,
)
from lensprint.worker.analysis.versions import PRNU_VERSION


@dataclass(frozen=True)
class UnitScoreSummary:
    """What one unit-scoring run wrote.

    Attributes
    ----------
    units : int
        Enrolled units with a fingerprint.
    compared, matched, not_comparable, failed : int
        Files compared with at least one unit, of them attributed to a unit; files of
        no enrolled sensor size; files that could not be read again.
    read_here : int
        Files this process read again because a comparison was not stored (the
        workers take them: at analysis, and for units enrolled since, before
        scoring; what is left here is what they could not take).
    reason : str or None
        Why nothing was scored.
    """

    units: int
    compared: int = 0
    matched: int = 0
    not_comparable: int = 0
    failed: int = 0
    read_here: int = 0
    reason: str | None = None


@dataclass(frozen=True, eq=False)
class EnrolledUnit:
    """A unit's current fingerprint build, its spectrum prepared on first use."""

    camera_id: int
    name: CameraName
    fingerprint_id: int
    crop: SensorCrop
    n_references: int
    blob: bytes

    def prepared(self, cache: dict[int, FingerprintSpectrum]) -> FingerprintSpectrum:
        """The fingerprint's spectrum (computed once per scoring run)."""
        if self.fingerprint_id not in cache:
            cache[self.fingerprint_id] = FingerprintSpectrum.of(unpack(self.blob), self.crop)
        return cache[self.fingerprint_id]


def current_units(session: Session) -> list[EnrolledUnit]:
    """Every enrolled unit's newest fingerprint of the current PRNU version."""
    newest = newest_fingerprints(session, with_arrays=True)
    cameras = {c.id: c for c in session.scalars(select(Camera).where(Camera.id.in_(newest)))}
    return [EnrolledUnit(camera_id, CameraName(cameras[camera_id].make, cameras[camera_id].model,
                                               cameras[camera_id].display,
                                               cameras[camera_id].unit or None),
                         row.id, SensorCrop(row.sensor_rows, row.sensor_cols, row.crop_rows,
                                            row.crop_cols), row.n_references,
                         row.fingerprint_blob)
            for camera_id, row in newest.items()]


def _claimed(make: str | None, model: str | None) -> CameraName | None:
    if not model:
        return None
    try:
        return normalise_camera(make, model)
    except ValueError:
        return None


def _mismatch_reason(claimed: CameraName | None, unit: EnrolledUnit, pce: float) -> str | None:
    if claimed is None or same_camera(claimed, CameraName(unit.name.make, unit.name.model,
                                                          unit.name.display)):
        return None
    return (f"sensor fingerprint matches unit {unit.name.unit} of {unit.name.display} "
            f"(PCE {pce:.0f})")


def score_photo(path: str, sha256: str, width: int, height: int, claimed: CameraName | None,
                units: list[EnrolledUnit], cache: dict[int, FingerprintSpectrum],
                stored: dict[int, UnitComparison] | None = None) -> dict:
    """The unit-match fields of one photo (keyword arguments of a :class:`UnitMatch`).

    ``stored`` holds the comparisons the analysis job already took, by fingerprint
    build id (:mod:`lensprint.worker.unit_comparisons`); the file is read again and
    its residual computed only for a sensor crop with a unit not among them.
    """
    stored = stored or {}
    comparable = [u for u in units if u.crop.rotations_for(height, width)]
    if not comparable:
        return {"status": "not_comparable", "reason": f"no comparable fingerprint (size "
                f"{width}x{height})", "flags": [], "details": {"units": []}}
    by_crop: dict[SensorCrop, list[EnrolledUnit]] = defaultdict(list)
    for unit in comparable:
        by_crop[unit.crop].append(unit)
    scores = []
    for crop, crop_units in by_crop.items():
        if all(unit.fingerprint_id in stored for unit in crop_units):
            scores += [(stored[unit.fingerprint_id], unit) for unit in crop_units]
            continue
        found = file_residual(path, sha256, crop)
        if found.residual is None:
            flags = ["hash_changed"] if found.reason.startswith("hash_changed") else []
            return {"status": "failed", "reason": found.reason, "flags": flags,
                    "details": {"units": []}}
        statistic = TestStatistic.of(found.residual, crop)
        for unit in crop_units:
            result = stored.get(unit.fingerprint_id) or compare(statistic, unit.prepared(cache))
            scores.append((result, unit))
    scores.sort(key=lambda pair: pair[0].pce, reverse=True)
    best, best_unit = scores[0]
    matched = best.pce >= MATCH_THRESHOLD
    fields = {"status": "compared", "reason": None, "best_pce": best.pce, "flags": [],
              "predicted_camera_id": best_unit.camera_id if matched else None,
              "details": {"threshold": MATCH_THRESHOLD, "units": [
                  {"camera_id": unit.camera_id, "unit": unit.name.unit,
                   "camera": unit.name.display, "fingerprint_id": unit.fingerprint_id,
                   "n_references": unit.n_references, "pce": round(result.pce, 2),
                   "quarter_turns": result.quarter_turns, "exact": result.exact}
                  for result, unit in scores]}}
    if matched:
        reason = _mismatch_reason(claimed, best_unit, best.pce)
        if reason is not None:
            fields["flags"] = ["exif_model_mismatch"]
            fields["details"]["exif_model_check"] = reason
    return fields


def _stored_comparisons(session: Session, files, fingerprint_ids: list[int]
                        ) -> dict[int, dict[int, UnitComparison]]:
    """file id → {fingerprint build id → comparison} taken by the analysis jobs."""
    stored: dict[int, dict[int, UnitComparison]] = defaultdict(dict)
    for row in session.scalars(select(FingerprintPce).where(
            FingerprintPce.file_id.in_(files), FingerprintPce.fingerprint_id.in_(fingerprint_ids),
            FingerprintPce.algorithm_version == PRNU_VERSION)):
        stored[row.file_id][row.fingerprint_id] = UnitComparison(row.pce, row.quarter_turns,
                                                                 row.exact)
    return stored


def score_case_units(factory: sessionmaker[Session], case_name: str) -> UnitScoreSummary:
    """Compare every analysed file of ``case_name`` with the enrolled units' fingerprints.

    Rows of the current PRNU version replace earlier rows of the case; rows of other
    versions are kept.
    """
    with factory() as session:
        case = find_case(session, case_name)
        units = current_units(session)
        if not units:
            return UnitScoreSummary(0, reason="no enrolled unit has a sensor fingerprint")
        files = select(CaseItem.file_id).where(CaseItem.case_id == case.id)
        images = load_analysed(session, files)
        paths = {}
        for file_id, path in session.execute(select(CaseItem.file_id, CaseItem.source_path)
                                             .where(CaseItem.case_id == case.id)
                                             .order_by(CaseItem.id)):
            paths.setdefault(file_id, path)
        case_id = case.id
        stored = _stored_comparisons(session, files, [unit.fingerprint_id for unit in units])
    cache: dict[int, FingerprintSpectrum] = {}
    rows, counts = [], defaultdict(int)
    for file_id, image in images.items():
        if image.width is None or image.height is None:
            continue
        fields = score_photo(paths[file_id], image.sha256, image.width, image.height,
                             _claimed(image.exif_make, image.exif_model), units, cache,
                             stored.get(file_id))
        counts[fields["status"]] += 1
        counts["matched"] += fields.get("predicted_camera_id") is not None
        counts["read_here"] += any(
            unit.fingerprint_id not in stored.get(file_id, {})
            for unit in units if unit.crop.rotations_for(image.height, image.width))
        rows.append(UnitMatch(case_id=case_id, file_id=file_id, algorithm_version=PRNU_VERSION,
                              **fields))
    with transaction(factory) as session:
        session.execute(delete(UnitMatch).where(UnitMatch.case_id == case_id,
                                                UnitMatch.algorithm_version == PRNU_VERSION))
        session.add_all(rows)
    return UnitScoreSummary(len(units), counts["compared"], counts["matched"],
                            counts["not_comparable"], counts["failed"], counts["read_here"])
