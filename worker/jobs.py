"""Running one analysis job: claim, read (hash re-checked), analyse, store, finish.

The same function runs inside a Celery task (scale-out) and inside lensprint's
local worker processes (embedded default). It is idempotent: a job that is done
or failed is left alone, and a redelivered job re-does nothing it already stored.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import time
from collections.abc import Iterator

from sqlalchemy import update
from sqlalchemy.orm import Session, sessionmaker

from lensprint.schema.base import utc_now
from lensprint.schema.database import transaction
from lensprint.schema.fingerprints import FingerprintPce
from lensprint.schema.jobs import AnalysisJob, JobStatus
from lensprint.worker.analysis.errors import AnalysisError
from lensprint.worker.analysis.header_signature import header_signature
from lensprint.worker.analysis.image_analysis import ImageAnalysis, Note, analyze_bytes
from lensprint.worker.config import WorkerLimits
from lensprint.worker.evidence.reader import read_evidence_at
from lensprint.worker.store import store_analysis, store_notes, store_pces
from lensprint.worker.unit_comparisons import compare_with_units

log = logging.getLogger(__name__)


def claim_job(factory: sessionmaker[Session], job_id: int, worker: str, *,
              reclaim_running: bool = True) -> bool:
    """Mark ``job_id`` running for ``worker``; False if it is already done or failed.

    ``reclaim_running`` also takes a job another delivery left running (a Celery
    task redelivered after its worker was killed); the local pool, which knows
    what each of its processes holds, claims only queued jobs.
    """
    states = [JobStatus.QUEUED, JobStatus.RUNNING] if reclaim_running else [JobStatus.QUEUED]
    with transaction(factory) as session:
        claimed = session.execute(
            update(AnalysisJob)
            .where(AnalysisJob.id == job_id, AnalysisJob.status.in_(states))
            .values(status=JobStatus.RUNNING, worker=worker[:200], started_at=utc_now(),
                    attempts=AnalysisJob.attempts + 1)
        ).rowcount
    return bool(claimed)


def _lock_unfinished(session: Session, job_id: int) -> AnalysisJob | None:
    """Lock the row of ``job_id`` for this transaction; None if it is done or failed.

    The first statement is a write, so two deliveries of one job serialise here on
    PostgreSQL (row lock) and on SQLite (write lock taken at once, no stale-snapshot
    "database is locked"); the later one then sees the job finished and stores nothing.
    """
    locked = session.execute(
        update(AnalysisJob)
        .where(AnalysisJob.id == job_id,
               AnalysisJob.status.in_([JobStatus.QUEUED, JobStatus.RUNNING]))
        .values(status=JobStatus.RUNNING)
    ).rowcount
    return session.get(AnalysisJob, job_id) if locked else None


def fail_job(factory: sessionmaker[Session], job_id: int, code: str, reason: str,
             *, flag: bool = False) -> None:
    """Finish ``job_id`` as failed with its reason (and a flag of the same code if asked)."""
    with transaction(factory) as session:
        job = _lock_unfinished(session, job_id)
        if job is None:
            return
        if flag:
            store_notes(session, job, [Note("flag", code, reason)])
        _finish(job, JobStatus.FAILED, code, reason)


def _finish(job: AnalysisJob, status: JobStatus, code: str | None, reason: str | None) -> None:
    job.status = status
    job.error_code = code
    job.error_reason = reason[:4000] if reason else None
    job.finished_at = utc_now()
    if job.started_at is not None:
        started = job.started_at
        finished = job.finished_at
        if started.tzinfo is None:  # SQLite returns naive UTC datetimes
            finished = finished.replace(tzinfo=None)
        job.duration_s = max(0.0, (finished - started).total_seconds())


class AnalysisTimeoutError(Exception):
    """Raised inside a worker process when one analysis exceeds its time limit."""


def _raise_timeout(_signum, _frame) -> None:
    raise AnalysisTimeoutError("analysis exceeded its time limit")


@contextlib.contextmanager
def _alarm(seconds: int | None) -> Iterator[None]:
    """Raise :class:`AnalysisTimeoutError` in this (main) thread after ``seconds``."""
    if not seconds:
        yield
        return
    previous = signal.signal(signal.SIGALRM, _raise_timeout)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _is_opencv_out_of_memory(exc: BaseException) -> bool:
    # OpenCV reports a failed allocation (the address-space limit) as cv2.error.
    return type(exc).__name__ == "error" and type(exc).__module__.startswith("cv2") and \
        ("Insufficient memory" in str(exc) or "Failed to allocate" in str(exc))


def _failure_code(exc: BaseException) -> str:
    if isinstance(exc, MemoryError) or _is_opencv_out_of_memory(exc):
        return "memory_limit"
    if isinstance(exc, AnalysisTimeoutError) or type(exc).__name__ == "SoftTimeLimitExceeded":
        return "time_limit"
    if isinstance(exc, AnalysisError):
        return exc.code
    return "analysis_crashed"


def _unit_pces(factory: sessionmaker[Session], job_id: int, data: bytes,
               result: ImageAnalysis, limits: WorkerLimits) -> list[FingerprintPce]:
    """The photo's PCE against the enrolled units' fingerprints of its size
    (:mod:`lensprint.worker.unit_comparisons`), or none when that fails: the
    analysis is kept, and scoring computes the missing comparisons itself."""
    if result.error is not None or result.width is None or result.height is None:
        return []
    try:
        return compare_with_units(factory, data, result.width, result.height,
                                  limits.max_pixels)
    except Exception:  # scoring falls back to its own residual; the batch goes on
        log.exception("job %s: sensor fingerprint comparison failed", job_id)
        return []


def run_job(factory: sessionmaker[Session], job_id: int, worker: str,
            limits: WorkerLimits | None = None, *, reclaim_running: bool = True,
            alarm: bool = False) -> JobStatus | None:
    """Analyse the file of ``job_id`` and store everything in one transaction.

    Returns the job's final status, or None when this call did not run it (no
    such job, already finished, or held by another worker). Errors of the file
    itself (unreadable, changed, corrupt) finish the job as failed with their
    reason; database errors propagate, so the caller may retry. ``alarm`` enforces
    the time limit with SIGALRM around the analysis alone (the local processes;
    Celery has its own).
    """
    limits = limits or WorkerLimits.from_env()
    if not claim_job(factory, job_id, worker, reclaim_running=reclaim_running):
        return None  # missing, already finished, or held by another worker
    with factory() as session:
        job = session.get(AnalysisJob, job_id)
        path, sha256 = job.source_path, job.file.sha256
    started = time.perf_counter()
    try:
        data = read_evidence_at(path, expected_sha256=sha256, max_bytes=limits.max_file_bytes)
    except AnalysisError as exc:
        fail_job(factory, job_id, exc.code, str(exc), flag=exc.code == "hash_changed")
        return JobStatus.FAILED
    try:
        with _alarm(limits.time_limit_s if alarm else None):
            # read_evidence has just checked these bytes against ``sha256``.
            result = analyze_bytes(data, max_pixels=limits.max_pixels, sha256=sha256)
            signature = header_signature(data, result.jpeg_header)
            pces = _unit_pces(factory, job_id, data, result, limits)
    except Exception as exc:  # a bug or a limit hit on one file must not stop the batch
        code = _failure_code(exc)
        log.exception("job %s: analysis raised %s", job_id, code)
        fail_job(factory, job_id, code, f"{type(exc).__name__}: {exc}"[:4000])
        return JobStatus.FAILED
    with transaction(factory) as session:
        job = _lock_unfinished(session, job_id)
        if job is None:  # another delivery finished first: store nothing twice
            with factory() as other:
                return other.get(AnalysisJob, job_id).status
        store_analysis(session, job, result, signature)
        store_pces(session, job, pces)
        if result.error is not None:
            _finish(job, JobStatus.FAILED, result.error_code, result.error)
        else:
            _finish(job, JobStatus.DONE, None, None)
        status = job.status
    log.info("job %s %s in %.2f s", job_id, status.value, time.perf_counter() - started)
    return status
