"""One report row per distinct file of a case (SPEC §2 ``report --format json``).

Each table is read with one query for the whole case, never one per image, so a
report over ten thousand images takes seconds.

Match fields (predicted camera, probability, zoom interval, match flags) come
from the file's ``lensprint_matches`` row of the newest model that scored it in
this case; ``model_version`` names that model so a row scored by an older model
than the current one is visible as such.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from lensprint.plugin.cases import find_case
from lensprint.plugin.fingerprints.views import UNIT_FIELDS, empty_unit_columns, unit_columns
from lensprint.plugin.report.containers import containers_of
from lensprint.plugin.report.flag_text import attribution_reasons
from lensprint.schema.containers import ContainerEvidence
from lensprint.schema.evidence import CaseItem, EvidenceFile
from lensprint.schema.jobs import AnalysisJob, AnalysisWarning, JobStatus
from lensprint.schema.measurements import DistortionEstimateRow, ExifRecordRow
from lensprint.schema.registry import Camera, CameraModelRow, Match
from lensprint.worker.analysis.versions import ANALYSIS_VERSION, DISTORTION_VERSION, EXIF_VERSION

# SPEC §2's keys, in this order (CSV columns too); never renamed.
REPORT_FIELDS = ("sha256", "path", "paths", "exif_make", "exif_model", "focal_length_mm",
                 "predicted_camera", "probability", "zoom_interval", "k1", "k2",
                 "distortion_status", "flags", "error", "predicted_unit", "unit_pce")
# SPEC §2's "deleted": the file was found only through deleted directory entries.
REPORT_FIELDS += ("deleted",)
# Added keys (SPEC allows additions): measurement quality, EXIF context, provenance.
EXTRA_FIELDS = ("status", "error_code", "k1_std", "k2_std", "n_lines", "residual_px",
                "distortion_reason", "exif_software", "exif_datetime_original",
                "model_version", "algorithm_version", "carved", *UNIT_FIELDS,
                "containers", "attribution_reasons", "open_set_basis", "open_set_can_reject")
ALL_FIELDS = REPORT_FIELDS + EXTRA_FIELDS

_JOB_COLUMNS = ("status", "error_code", "error_reason", "algorithm_version")
_EXIF_COLUMNS = ("make", "model", "focal_length_mm", "software", "datetime_original")
_ESTIMATE_COLUMNS = ("status", "k1", "k2", "k1_std", "k2_std", "n_lines", "residual_px",
                     "reason")


def _by_file(session: Session, model, columns: tuple[str, ...], file_ids,
             version: str) -> dict[int, Any]:
    # Named columns, not whole objects: EXIF tags and estimator details are large
    # JSON documents the report never shows.
    query = (select(model.file_id, *(getattr(model, c) for c in columns))
             .where(model.file_id.in_(file_ids), model.algorithm_version == version))
    return {row.file_id: row for row in session.execute(query)}


def _newest_matches(session: Session, case_id: int) -> dict[int, Any]:
    """file id → its match (with camera display and model version), newest model per file."""
    found: dict[int, Any] = {}
    query = (select(Match.file_id, Match.probability, Match.zoom_interval, Match.flags,
                    Match.details, Camera.display, CameraModelRow.version)
             .join(CameraModelRow, CameraModelRow.id == Match.model_id)
             .outerjoin(Camera, Camera.id == Match.predicted_camera_id)
             .where(Match.case_id == case_id).order_by(Match.model_id))
    for row in session.execute(query):
        found[row.file_id] = row  # ascending model id: the newest wins
    return found


def _analysis_flags(session: Session, file_ids) -> dict[int, list[str]]:
    flags: dict[int, list[str]] = defaultdict(list)
    for file_id, code in session.execute(
            select(AnalysisWarning.file_id, AnalysisWarning.code)
            .where(AnalysisWarning.file_id.in_(file_ids), AnalysisWarning.kind == "flag",
                   AnalysisWarning.algorithm_version == ANALYSIS_VERSION)
            .order_by(AnalysisWarning.id)):
        if code not in flags[file_id]:
            flags[file_id].append(code)
    return flags


def _status(job) -> str | None:
    return None if job is None else JobStatus(job.status).value


def _error(job) -> str | None:
    if job is not None and job.error_reason:
        return f"{job.error_code}: {job.error_reason}"
    if job is None or _status(job) in ("queued", "running"):
        return f"not analysed yet ({_status(job) or 'no job'})"
    return None


def case_rows(session: Session, case_name: str) -> list[dict[str, Any]]:
    """Report rows of ``case_name``, one per distinct sha256, in order of first finding.

    Parameters
    ----------
    session : Session
    case_name : str

    Returns
    -------
    list of dict
        Keys `ALL_FIELDS`; SPEC §2's `REPORT_FIELDS` first.

    Raises
    ------
    LensprintError
        If there is no such case.
    """
    case = find_case(session, case_name)
    items = session.execute(
        select(CaseItem.file_id, CaseItem.source_path, EvidenceFile.sha256, CaseItem.deleted,
               CaseItem.carved)
        .join(EvidenceFile, EvidenceFile.id == CaseItem.file_id)
        .where(CaseItem.case_id == case.id).order_by(CaseItem.id)).all()
    paths: dict[int, list[str]] = defaultdict(list)
    sha: dict[int, str] = {}
    deleted: dict[int, bool] = {}
    carved: dict[int, bool] = {}
    for file_id, path, digest, item_deleted, item_carved in items:
        if path not in paths[file_id]:
            paths[file_id].append(path)
        sha[file_id] = digest
        deleted[file_id] = deleted.get(file_id, True) and bool(item_deleted)
        carved[file_id] = carved.get(file_id, True) and bool(item_carved)
    ids = select(CaseItem.file_id).where(CaseItem.case_id == case.id).scalar_subquery()
    jobs = _by_file(session, AnalysisJob, _JOB_COLUMNS, ids, ANALYSIS_VERSION)
    exifs = _by_file(session, ExifRecordRow, _EXIF_COLUMNS, ids, EXIF_VERSION)
    estimates = _by_file(session, DistortionEstimateRow, _ESTIMATE_COLUMNS, ids,
                         DISTORTION_VERSION)
    flags = _analysis_flags(session, ids)
    matches = _newest_matches(session, case.id)
    units = unit_columns(session, case.id)  # sensor fingerprints (issue #15)
    known_containers = set(session.scalars(  # disk images and archives (issue #16)
        select(ContainerEvidence.path).where(ContainerEvidence.case_id == case.id)))
    rows = []
    for file_id, file_paths in paths.items():
        job, record, estimate = jobs.get(file_id), exifs.get(file_id), estimates.get(file_id)
        match = matches.get(file_id)
        row_flags = list(flags.get(file_id, []))
        for code in (match.flags or []) if match else []:
            if code not in row_flags:  # a flag raised by analysis and by scoring is one flag
                row_flags.append(code)
        unit = units.get(file_id) or empty_unit_columns()
        row_flags.extend(code for code in unit.pop("unit_flags") if code not in row_flags)
        rows.append({
            "sha256": sha[file_id],
            "path": file_paths[0],
            "paths": file_paths,
            "exif_make": record.make if record else None,
            "exif_model": record.model if record else None,
            "focal_length_mm": record.focal_length_mm if record else None,
            "predicted_camera": match.display if match else None,
            "probability": match.probability if match else None,
            "zoom_interval": match.zoom_interval if match else None,
            "k1": estimate.k1 if estimate else None,
            "k2": estimate.k2 if estimate else None,
            "distortion_status": estimate.status if estimate else None,
            "flags": row_flags,
            "error": _error(job),
            "predicted_unit": unit["predicted_unit"],
            "unit_pce": unit["unit_pce"],
            "deleted": deleted[file_id],
            "status": _status(job),
            "error_code": job.error_code if job else None,
            "k1_std": estimate.k1_std if estimate else None,
            "k2_std": estimate.k2_std if estimate else None,
            "n_lines": estimate.n_lines if estimate else None,
            "residual_px": estimate.residual_px if estimate else None,
            "distortion_reason": estimate.reason if estimate else None,
            "exif_software": record.software if record else None,
            "exif_datetime_original": record.datetime_original if record else None,
            "model_version": match.version if match else None,
            "algorithm_version": job.algorithm_version if job else None,
            "carved": carved[file_id],
            **{name: unit[name] for name in UNIT_FIELDS},
            "containers": containers_of(file_paths, known_containers),
            "attribution_reasons": attribution_reasons(match.flags, match.details)
            if match else [],
            "open_set_basis": list((match.details or {}).get("open_set_basis") or [])
            if match else [],
            "open_set_can_reject": (match.details or {}).get("picture_can_reject")
            if match else None,
        })
    return rows


def shown_probability(row: dict[str, Any]) -> float | None:
    """The p a person is shown: only beside a named camera. Beside none
    (``unknown_camera``, nothing scorable) a number would read as confidence in no
    camera; the JSON row keeps the picture's top p."""
    return row["probability"] if row["predicted_camera"] else None


def flagged_first(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows with flags or errors first (what an examiner reads first), then by path."""
    return sorted(rows, key=lambda r: (not r["flags"] and not r["error"], r["path"]))
