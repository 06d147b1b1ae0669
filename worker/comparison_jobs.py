"""Follow-up comparisons: a photo analysed before a unit was enrolled or extended.

The analysis job compares each photo with the fingerprint builds current when it
runs (:mod:`lensprint.worker.unit_comparisons`).  A build made later (a unit
enrolled, or extended with more references) has no PCE for the photos analysed
before it.  Those PCEs are computed here, in the worker processes (the local pool
or a Celery task, as the analysis), never in the process that scores the case.

There is no queue table: the queue is what the database lacks.  A file is due
(:func:`files_missing_comparisons`) while it was analysed at a size that a current
build fits and has no ``lensprint_pces`` row for that build.
:func:`run_comparison` computes just those rows and stores each once, so running
it twice, or in two workers at the same time, stores the same rows once.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable

from sqlalchemy import Select, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from lensprint.schema.database import transaction
from lensprint.schema.evidence import EvidenceFile
from lensprint.schema.fingerprints import FingerprintPce
from lensprint.schema.jobs import AnalysisJob, JobStatus, done_file_ids
from lensprint.schema.measurements import ImageRecord
from lensprint.worker.analysis.versions import ANALYSIS_VERSION, PRNU_VERSION
from lensprint.worker.config import WorkerLimits
from lensprint.worker.evidence.reader import read_evidence_at
from lensprint.worker.store import store_file_pces
from lensprint.worker.unit_comparisons import (
    FingerprintBuild,
    comparable_builds,
    compare_with_builds,
    current_builds,
)

log = logging.getLogger(__name__)


def _analysed_sizes(session: Session, file_ids: Select | Iterable[int]) -> dict[int, tuple]:
    """file id -> (width, height) of the files among ``file_ids`` analysed at the
    current analysis version (the size scoring compares by)."""
    done = done_file_ids(file_ids, ANALYSIS_VERSION)
    rows = session.execute(
        select(ImageRecord.file_id, ImageRecord.width, ImageRecord.height)
        .where(ImageRecord.file_id.in_(done), ImageRecord.algorithm_version == ANALYSIS_VERSION))
    return {row.file_id: (row.width, row.height) for row in rows}


def _missing_builds(builds: list[FingerprintBuild], size: tuple, have: set[int]
                    ) -> list[FingerprintBuild]:
    return [b for b in comparable_builds(builds, *size) if b.id not in have]


def files_missing_comparisons(session: Session, file_ids: Select | Iterable[int]) -> list[int]:
    """The files among ``file_ids`` that lack the PCE of a current build of their size.

    Parameters
    ----------
    session : Session
    file_ids : select of file ids, or ids
        For example the files of one case.

    Returns
    -------
    list of int
        Sorted file ids; empty when no unit is enrolled or nothing is missing.
    """
    builds = current_builds(session)
    if not builds:
        return []
    sizes = _analysed_sizes(session, file_ids)
    have: dict[int, set[int]] = {}
    for file_id, build_id in session.execute(
            select(FingerprintPce.file_id, FingerprintPce.fingerprint_id)
            # The caller's select, not the ids: SQLite takes at most 32,766
            # parameters, fewer than the files of a large case.
            .where(FingerprintPce.file_id.in_(file_ids),
                   FingerprintPce.fingerprint_id.in_([b.id for b in builds]),
                   FingerprintPce.algorithm_version == PRNU_VERSION)):
        have.setdefault(file_id, set()).add(build_id)
    return sorted(file_id for file_id, size in sizes.items()
                  if _missing_builds(builds, size, have.get(file_id, set())))


def _source(session: Session, file_id: int) -> tuple[str, str] | None:
    """(path, sha256) of the file's newest finished analysis: the bytes were read there."""
    row = session.execute(
        select(AnalysisJob.source_path, EvidenceFile.sha256)
        .join(EvidenceFile, EvidenceFile.id == AnalysisJob.file_id)
        .where(AnalysisJob.file_id == file_id, AnalysisJob.status == JobStatus.DONE,
               AnalysisJob.algorithm_version == ANALYSIS_VERSION)
        .order_by(AnalysisJob.id.desc()).limit(1)).first()
    return (row.source_path, row.sha256) if row else None


def run_comparison(factory: sessionmaker[Session], file_id: int,
                   limits: WorkerLimits | None = None) -> int:
    """Compute and store the PCEs that ``file_id`` lacks against the current builds.

    The file is read again (read-only, its sha256 re-checked) and decoded as the
    analysis did; nothing is read when nothing is missing.

    Returns
    -------
    int
        Rows stored by this call (0 when another delivery stored them first).

    Raises
    ------
    AnalysisError
        The file cannot be read again or has changed (scoring then records why).
    """
    limits = limits or WorkerLimits.from_env()
    with factory() as session:
        builds = current_builds(session)
        size = _analysed_sizes(session, [file_id]).get(file_id)
        if not builds or size is None:
            return 0
        have = set(session.scalars(select(FingerprintPce.fingerprint_id).where(
            FingerprintPce.file_id == file_id, FingerprintPce.algorithm_version == PRNU_VERSION)))
        wanted = _missing_builds(builds, size, have)
        source = _source(session, file_id) if wanted else None
    if not wanted or source is None:
        return 0
    path, sha256 = source
    data = read_evidence_at(path, expected_sha256=sha256, max_bytes=limits.max_file_bytes)
    computed = [(row.fingerprint_id, row.algorithm_version, row.pce, row.quarter_turns,
                 row.exact) for row in compare_with_builds(factory, data, wanted,
                                                           limits.max_pixels)]
    # Two deliveries of one file may race to the unique (file, build, version): the
    # loser's insert fails, and its second pass finds the rows and adds nothing.
    for attempt in range(2):
        try:
            with transaction(factory) as session:
                return store_file_pces(session, file_id, [
                    FingerprintPce(fingerprint_id=build_id, algorithm_version=version, pce=pce,
                                   quarter_turns=turns, exact=exact)
                    for build_id, version, pce, turns, exact in computed])
        except IntegrityError:
            if attempt:
                raise
            log.info("file %s: comparisons stored by another worker meanwhile", file_id)
    return 0
