"""The embedded default: local worker processes that run the same job code as Celery.

Why not a Celery worker on a local transport: SERVICES.md measured that the
filesystem and SQLite transports lose prefetched messages when a worker is
killed, and are slower (17–45 tasks/s) than needed. Here the database is the
queue's source of truth: the parent hands one job id at a time to each child
over a pipe, so it always knows which job a child holds. A child that dies
(memory exhaustion, a crash in native code) or overruns the hard time limit is
replaced, and its job is retried once and then failed with the reason.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import multiprocessing as mp
import os
import resource
import signal
import socket
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait

from sqlalchemy import select

from lensprint.schema.database import (
    make_engine,
    retry_transient,
    session_factory,
    transaction,
)
from lensprint.schema.jobs import AnalysisJob, JobStatus
from lensprint.worker.comparison_jobs import run_comparison
from lensprint.worker.config import WorkerLimits
from lensprint.worker.heap import keep_heap
from lensprint.worker.jobs import fail_job, run_job
from lensprint.worker.threads import use_single_numeric_thread

log = logging.getLogger(__name__)

# A child gets this much longer than the soft limit before it is killed.
_HARD_LIMIT_GRACE_S = 15
_MAX_ATTEMPTS = 2

#: The two kinds of work a child runs: an analysis job (by job id) and the
#: follow-up comparisons of an analysed file (by file id, :mod:`comparison_jobs`).
ANALYSE, COMPARE = "analyse", "compare"


# Transient database errors (a dropped connection, a lock held too long) are
# retried with exponential backoff this many times before the process gives up.
_DB_RETRIES = 6
_DB_BACKOFF_S = 0.5


def _run_with_retries(factory, job_id: int, name: str, limits: WorkerLimits) -> JobStatus | None:
    """run_job, retrying transient database errors (never a file's own failure)."""
    return retry_transient(
        lambda: run_job(factory, job_id, name, limits, reclaim_running=False, alarm=True),
        retries=_DB_RETRIES, first_delay_s=_DB_BACKOFF_S, max_delay_s=30.0,
        what=f"job {job_id}")


def _compare_with_retries(factory, file_id: int, limits: WorkerLimits) -> JobStatus:
    """run_comparison, retrying transient database errors; a file that cannot be read
    again is left to scoring, which records why."""
    try:
        retry_transient(lambda: run_comparison(factory, file_id, limits),
                        retries=_DB_RETRIES, first_delay_s=_DB_BACKOFF_S, max_delay_s=30.0,
                        what=f"comparisons of file {file_id}")
    except Exception:  # one file's failure must not stop the batch
        log.exception("file %s: follow-up sensor fingerprint comparison failed", file_id)
        return JobStatus.FAILED
    return JobStatus.DONE


def _child_main(database_url: str, limits: WorkerLimits, conn: Connection) -> None:
    """Loop of a worker process: receive a work item (kind, id), run it, answer with
    its status."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop
    if limits.memory_limit_mb > 0:
        limit = limits.memory_limit_mb * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    use_single_numeric_thread()
    keep_heap()
    factory = session_factory(make_engine(database_url))
    name = f"{socket.gethostname()}:{os.getpid()}"
    while True:
        try:
            item = conn.recv()
        except EOFError:
            return
        if item is None:
            return
        kind, item_id = item
        if kind == COMPARE:
            status = _compare_with_retries(factory, item_id, limits)
        else:
            status = _run_with_retries(factory, item_id, name, limits)
        conn.send((item_id, status.value if status else None))


@dataclass
class _Child:
    process: mp.process.BaseProcess
    conn: Connection
    job_id: int | None = None  # the id of the item it holds (a job, or a file)
    kind: str = ANALYSE
    started: float = 0.0


@dataclass(frozen=True)
class PoolSummary:
    """What one run of the local pool did."""

    done: int
    failed: int
    restarted_processes: int


class LocalWorkerPool:
    """Run queued jobs in ``processes`` local processes until none is left.

    Parameters
    ----------
    database_url : str
        The evidence database (the children open their own connections).
    processes : int
        Number of worker processes (default: one per core).
    limits : WorkerLimits
        Per-task time and memory limits.
    """

    def __init__(self, database_url: str, processes: int | None = None,
                 limits: WorkerLimits | None = None) -> None:
        self.database_url = database_url
        self.processes = max(1, processes or os.cpu_count() or 1)
        self.limits = limits or WorkerLimits.from_env()
        self._engine = make_engine(database_url)
        self._factory = session_factory(self._engine)
        # spawn: children must not inherit the parent's database connections or threads.
        self._context = mp.get_context("spawn")
        self._children: list[_Child] = []
        self.restarted = 0

    def _spawn(self) -> _Child:
        parent_conn, child_conn = self._context.Pipe()
        process = self._context.Process(
            target=_child_main, args=(self.database_url, self.limits, child_conn),
            daemon=True, name="lensprint-worker")
        process.start()
        child_conn.close()
        return _Child(process, parent_conn)

    def _queued_job_ids(self, job_ids: Iterable[int] | None) -> list[int]:
        with self._factory() as session:
            query = select(AnalysisJob.id).where(AnalysisJob.status == JobStatus.QUEUED)
            if job_ids is not None:
                wanted = set(job_ids)
                return [i for i in session.scalars(query.order_by(AnalysisJob.id)) if i in wanted]
            return list(session.scalars(query.order_by(AnalysisJob.id)))

    def _lost_child(self, child: _Child, reason: str, code: str) -> bool:
        """Record what happened to the job of a child that died or was killed.

        Returns True when the job is finished (failed), False when it is queued again.
        """
        job_id = child.job_id
        if job_id is None:
            return False
        if child.kind == COMPARE:  # no job row: the missing PCEs are the record
            self._compare_attempts[job_id] += 1
            retry = self._compare_attempts[job_id] < _MAX_ATTEMPTS
            if retry:
                self._pending.append((COMPARE, job_id))
            log.warning("worker process comparing file %s lost: %s", job_id, reason)
            return not retry
        with transaction(self._factory) as session:
            job = session.get(AnalysisJob, job_id)
            retry = job is not None and job.status == JobStatus.RUNNING and \
                job.attempts < _MAX_ATTEMPTS
            if retry:
                job.status = JobStatus.QUEUED
        if retry:
            self._pending.append((ANALYSE, job_id))
        else:
            fail_job(self._factory, job_id, code, reason)
        log.warning("worker process for job %s lost: %s", job_id, reason)
        return not retry

    def run(self, job_ids: Iterable[int] | None = None,
            on_event: Callable[[int, str | None], None] | None = None) -> PoolSummary:
        """Process the queued jobs (all, or those among ``job_ids``); return counts."""
        return self._drain([(ANALYSE, i) for i in self._queued_job_ids(job_ids)], on_event)

    def compare(self, file_ids: Iterable[int],
                on_event: Callable[[int, str | None], None] | None = None) -> PoolSummary:
        """Compute the missing sensor-fingerprint comparisons of ``file_ids``
        (:func:`~lensprint.worker.comparison_jobs.run_comparison`); return counts
        (failed: a file that could not be read again, or a process lost twice)."""
        return self._drain([(COMPARE, i) for i in file_ids], on_event)

    def _drain(self, items: list[tuple[str, int]],
               on_event: Callable[[int, str | None], None] | None) -> PoolSummary:
        self._pending = collections.deque(items)
        self._compare_attempts: collections.Counter[int] = collections.Counter()
        done = failed = 0
        if not self._pending:
            return PoolSummary(0, 0, 0)
        self._children = [self._spawn() for _ in range(min(self.processes, len(self._pending)))]
        try:
            while self._pending or any(c.job_id is not None for c in self._children):
                for child in self._children:
                    if child.job_id is None and self._pending:
                        child.kind, child.job_id = self._pending.popleft()
                        child.started = time.monotonic()
                        child.conn.send((child.kind, child.job_id))
                ready = wait([c.conn for c in self._children]
                             + [c.process.sentinel for c in self._children], timeout=1.0)
                for index, child in enumerate(list(self._children)):
                    status: str | None = None
                    if child.conn in ready:
                        try:
                            _, status = child.conn.recv()
                        except (EOFError, OSError):
                            status = "lost"
                        else:
                            if status is None:
                                # finished or held by another worker (a second drain)
                                child.job_id = None
                                continue
                            done += status == "done"
                            failed += status != "done"
                            if on_event:
                                on_event(child.job_id, status)
                            child.job_id = None
                            continue
                    overran = child.job_id is not None and time.monotonic() - child.started > \
                        self.limits.time_limit_s + _HARD_LIMIT_GRACE_S
                    if status == "lost" or not child.process.is_alive() or overran:
                        if overran:
                            child.process.kill()
                            finished = self._lost_child(
                                child, "analysis exceeded the hard time limit of "
                                f"{self.limits.time_limit_s + _HARD_LIMIT_GRACE_S} s",
                                "time_limit")
                        else:
                            child.process.join(1)
                            finished = self._lost_child(
                                child, "worker process died (exit code "
                                f"{child.process.exitcode}): memory limit or crash",
                                "worker_died")
                        # A job queued again is counted once, when its retry ends.
                        if finished and on_event:
                            on_event(child.job_id, None)
                        child.conn.close()
                        self._children[index] = self._spawn()
                        self.restarted += 1
        finally:
            self.close()
        return PoolSummary(done, failed, self.restarted)

    def close(self) -> None:
        """Stop every child process."""
        for child in self._children:
            with contextlib.suppress(BrokenPipeError, OSError):
                child.conn.send(None)
        for child in self._children:
            child.process.join(5)
            if child.process.is_alive():
                child.process.kill()
        self._children = []
        self._engine.dispose()  # the parent's own connections
