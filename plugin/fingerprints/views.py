"""What reports and ``profiles`` show of sensor fingerprints (no array is read here)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from lensprint.plugin.fingerprints.stored import newest_fingerprints
from lensprint.schema.fingerprints import PrnuReference, UnitMatch
from lensprint.schema.registry import Camera
from lensprint.worker.analysis.versions import PRNU_VERSION

UNIT_FIELDS = ("unit_camera", "unit_status", "unit_reason", "unit_pces")
"""Report keys added beside SPEC §2's ``predicted_unit`` and ``unit_pce``."""


def unit_columns(session: Session, case_id: int) -> dict[int, dict[str, Any]]:
    """file id → ``predicted_unit``, ``unit_pce``, :data:`UNIT_FIELDS` and ``unit_flags``.

    ``unit_pces`` is the PCE of every unit compared, highest first (HTML bars).
    """
    query = (select(UnitMatch.file_id, UnitMatch.status, UnitMatch.reason, UnitMatch.best_pce,
                    UnitMatch.flags, UnitMatch.details, Camera.unit, Camera.display)
             .outerjoin(Camera, Camera.id == UnitMatch.predicted_camera_id)
             .where(UnitMatch.case_id == case_id,
                    UnitMatch.algorithm_version == PRNU_VERSION))
    columns = {}
    for row in session.execute(query):
        reason = row.reason or (row.details or {}).get("exif_model_check")
        columns[row.file_id] = {
            "predicted_unit": row.unit, "unit_pce": row.best_pce,
            "unit_camera": row.display, "unit_status": row.status, "unit_reason": reason,
            "unit_pces": [{"unit": u["unit"], "camera": u["camera"], "pce": u["pce"]}
                          for u in (row.details or {}).get("units", [])],
            "unit_flags": list(row.flags or [])}
    return columns


def empty_unit_columns() -> dict[str, Any]:
    """The unit fields of a file that was never compared with a unit."""
    return {"predicted_unit": None, "unit_pce": None, "unit_camera": None,
            "unit_status": None, "unit_reason": None, "unit_pces": [], "unit_flags": []}


def fingerprint_profiles(session: Session) -> dict[int, dict[str, Any]]:
    """camera id → its newest fingerprint: references (flat/natural), quality, size."""
    newest = newest_fingerprints(session)
    refused = dict(session.execute(
        select(PrnuReference.camera_id, func.count())
        .where(PrnuReference.status == "refused",
               PrnuReference.algorithm_version == PRNU_VERSION)
        .group_by(PrnuReference.camera_id)).all())
    return {camera_id: {
        "fingerprint_id": row.id, "algorithm_version": row.algorithm_version,
        "sensor": f"{row.sensor_cols}x{row.sensor_rows}",
        "crop": f"{row.crop_cols}x{row.crop_rows}", "references": row.n_references,
        "flat_references": row.n_flat, "natural_references": row.n_references - row.n_flat,
        "refused_references": refused.get(camera_id, 0),
        "leave_one_out_pce_median": row.quality.get("leave_one_out_median"),
        "leave_one_out_pce_min": row.quality.get("leave_one_out_min"),
        "warnings": row.quality.get("warnings", [])}
        for camera_id, row in newest.items()}


def unit_cell(row: dict[str, Any]) -> str:
    """The report table's "unit (PCE)" cell: the matched unit, the best PCE, or why none."""
    if row.get("unit_status") == "compared":
        pce = f"{row['unit_pce']:.0f}"
        return f"{row['predicted_unit']} ({pce})" if row["predicted_unit"] else f"none ({pce})"
    if row.get("unit_status") == "not_comparable":
        return "no comparable size"
    if row.get("unit_status") == "failed":
        return "unreadable"
    return "—"
