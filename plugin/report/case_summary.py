"""The case at a glance: counts, cameras found, flags by kind, and what could not be
analysed and why (failed jobs, unmeasurable distortion, paths ingest could not read)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from lensprint.schema.containers import ContainerEvidence
from lensprint.schema.evidence import IngestProblem

NOT_SCORED = "not scored"
NO_CAMERA_FITS = "no enrolled camera fits"


@dataclass(frozen=True)
class Failure:
    """Files that share one failure code, with the reason of each."""

    code: str
    files: tuple[tuple[str, str], ...]  # (path, reason)


@dataclass(frozen=True)
class CaseSummary:
    """Counts over every file of the case (filters do not apply here).

    Attributes
    ----------
    files, items : int
        Distinct files (by sha256) and the paths they were found at.
    by_status : dict
        Job status → files (``"no job"`` when none exists).
    cameras : dict
        Predicted camera → files, with `NO_CAMERA_FITS` for matches without a
        camera and `NOT_SCORED` for files without a match; most frequent first.
    flags : dict
        Flag → files carrying it, most frequent first.
    failures : tuple of Failure
        Failed (or never finished) analyses grouped by error code.
    distortion_unmeasured : dict
        Distortion status (other than ok) → files: k is null there, with a reason.
    ingest_problems : tuple of (path, code, message)
        Paths found at ingest that could not be registered.
    containers : tuple of ContainerEvidence
        Disk images and archives of the case, with digests, acquisition record
        and whether their stored hash verified (or that verification was skipped).
    """

    files: int
    items: int
    by_status: dict[str, int]
    cameras: dict[str, int]
    flags: dict[str, int]
    failures: tuple[Failure, ...]
    distortion_unmeasured: dict[str, int]
    ingest_problems: tuple[tuple[str, str, str], ...]
    containers: tuple[ContainerEvidence, ...] = ()


def _camera_label(row: dict[str, Any]) -> str:
    if row["predicted_camera"]:
        return row["predicted_camera"]
    return NO_CAMERA_FITS if row["model_version"] else NOT_SCORED


def summarise_case(session: Session, case_id: int,
                   rows: Sequence[dict[str, Any]]) -> CaseSummary:
    """Summarise ``rows`` (all rows of the case) and read its ingest problems.

    Parameters
    ----------
    session : Session
    case_id : int
    rows : sequence of dict
        `rows.case_rows` of the case, unfiltered.

    Returns
    -------
    CaseSummary
    """
    failures: dict[str, list[tuple[str, str]]] = {}
    for row in rows:
        if row["error"]:
            code = row["error_code"] or (row["status"] or "no job")
            failures.setdefault(code, []).append((row["path"], row["error"]))
    problems = tuple(
        (p.path, p.code, p.message) for p in session.execute(
            select(IngestProblem.path, IngestProblem.code, IngestProblem.message)
            .where(IngestProblem.case_id == case_id).order_by(IngestProblem.id)))
    unmeasured = Counter(r["distortion_status"] for r in rows
                         if r["distortion_status"] not in (None, "ok"))
    return CaseSummary(
        files=len(rows),
        items=sum(len(r["paths"]) for r in rows),
        by_status=dict(Counter(r["status"] or "no job" for r in rows).most_common()),
        cameras=dict(Counter(_camera_label(r) for r in rows).most_common()),
        flags=dict(Counter(f for r in rows for f in r["flags"]).most_common()),
        failures=tuple(Failure(code, tuple(files)) for code, files in sorted(failures.items())),
        distortion_unmeasured=dict(unmeasured.most_common()),
        ingest_problems=problems,
        containers=tuple(session.scalars(select(ContainerEvidence).where(
            ContainerEvidence.case_id == case_id).order_by(ContainerEvidence.id))),
    )
