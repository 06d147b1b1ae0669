"""Getting queued jobs done: local processes (embedded) or Celery tasks (scale-out)."""

from __future__ import annotations

import datetime as dt
import logging
import os
import socket
import time
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING
from urllib.parse import urlsplit

from sqlalchemy import Select, select
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session, sessionmaker

from lensprint.schema.base import utc_now
from lensprint.schema.database import retry_transient, transaction
from lensprint.schema.jobs import AnalysisJob, JobStatus
from lensprint.worker.config import RedeliverySettings
from lensprint.worker.local_pool import LocalWorkerPool, PoolSummary

if TYPE_CHECKING:
    from lensprint.plugin.progress import ComparisonProgress

log = logging.getLogger(__name__)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # A killed worker stays a zombie until something reaps it, and signal 0 still
    # reaches a zombie: its state in /proc tells that it is gone.
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as handle:
            state = handle.read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True
    return state not in ("Z", "X")


def _is_dead_local_worker(worker: str | None) -> bool:
    host, _, pid = (worker or "").rpartition(":")
    return host == socket.gethostname() and pid.isdigit() and not _pid_alive(int(pid))


def requeue_stale(factory: sessionmaker[Session], job_ids: Iterable[int] | None = None, *,
                  older_than_s: float | None = None) -> list[int]:
    """Put back in the queue running jobs whose worker is gone.

    A job is stale when its worker was a process on this machine that no longer
    exists, or (for workers elsewhere) when it has been running longer than
    ``older_than_s``. Returns the ids requeued.
    """
    if older_than_s is None:
        older_than_s = RedeliverySettings.from_env().stale_after_s
    cutoff = utc_now() - dt.timedelta(seconds=older_than_s)
    requeued: list[int] = []
    with transaction(factory) as session:
        query = select(AnalysisJob).where(AnalysisJob.status == JobStatus.RUNNING)
        wanted = set(job_ids) if job_ids is not None else None
        for job in session.scalars(query):
            if wanted is not None and job.id not in wanted:
                continue
            started = job.started_at
            if started is not None and started.tzinfo is None:
                started = started.replace(tzinfo=dt.UTC)
            if _is_dead_local_worker(job.worker) or (started is not None and started < cutoff):
                job.status = JobStatus.QUEUED
                requeued.append(job.id)
    return requeued


class Reaper:
    """What a waiting ``lensprint ingest`` does so that no job of its case is lost.

    Every ``reap_interval_s`` it requeues and re-sends jobs whose worker is gone
    (:func:`requeue_stale`). When the case has not moved for ``stale_after_s``
    and nothing is running, it sends every queued job again: the broker lost its
    messages (Redis restarted without persistence). Duplicates are harmless: a
    task of a finished job does nothing, and two deliveries of one job store once.
    """

    def __init__(self, factory: sessionmaker[Session], case: str, broker_url: str,
                 settings: RedeliverySettings | None = None) -> None:
        self.factory = factory
        self.case = case
        self.broker_url = broker_url
        self.settings = settings or RedeliverySettings.from_env()
        self._last_reap = self._last_change = time.monotonic()
        self._last_counts: tuple[int, ...] | None = None
        self.resent = 0

    def status(self, attempts: int = 8):
        """The case's status, riding out transient database errors (dropped connections)."""
        from lensprint.plugin.status import case_status

        return retry_transient(lambda: case_status(self.factory, self.case)[0],
                               retries=attempts - 1, first_delay_s=0.25, max_delay_s=10.0,
                               what="status", errors=(OperationalError,))

    def tick(self, counts: tuple[int, ...]) -> list[int]:
        """Call with the case's (queued, running, done, failed); returns the ids re-sent."""
        from lensprint.plugin.ingest import unfinished_job_ids

        now = time.monotonic()
        if counts != self._last_counts:
            self._last_counts, self._last_change = counts, now
        if now - self._last_reap < self.settings.reap_interval_s:
            return []
        self._last_reap = now
        try:
            unfinished = unfinished_job_ids(self.factory, self.case)
            resend = requeue_stale(self.factory, unfinished)
        except OperationalError as exc:  # a dropped connection: try again next time
            log.warning("reaper: transient database error (%s)", type(exc.orig).__name__)
            return []
        queued, running = counts[0], counts[1]
        if queued and not running and now - self._last_change > self.settings.stale_after_s:
            self._last_change = now
            if broker_queue_length(self.broker_url) == 0:  # lost, not merely waiting
                resend = unfinished
        if resend:
            try:
                enqueue_celery(resend, self.broker_url)
            except Exception as exc:  # broker down: the jobs stay queued, sent once it is back
                log.warning("cannot re-send %d jobs to the broker (%s); will retry",
                            len(resend), type(exc).__name__)
                self._last_change = now - self.settings.stale_after_s - 1
                return []
            self.resent += len(resend)
        return resend


def run_embedded(database_url: str, job_ids: Iterable[int] | None, *,
                 processes: int | None = None,
                 on_event: Callable[[int, str | None], None] | None = None) -> PoolSummary:
    """Run the queued jobs (all, or those among ``job_ids``) in local worker processes."""
    pool = LocalWorkerPool(database_url, processes=processes)
    return pool.run(job_ids, on_event=on_event)


def broker_queue_length(broker_url: str) -> int | None:
    """Messages waiting in the Celery queue at ``broker_url`` (None if it cannot tell)."""
    from lensprint.worker.celery_app import create_app

    app = create_app(broker_url)
    try:
        with app.connection_for_read() as connection:
            queue = app.conf.task_default_queue
            # (re)declared, as every worker does: a restarted Redis has lost the binding too
            return connection.default_channel.queue_declare(queue).message_count
    except Exception:  # the broker is down: cannot tell
        return None
    finally:
        app.close()


def enqueue_celery(job_ids: Iterable[int], broker_url: str) -> int:
    """Send one ``lensprint.analyze_image`` task per job id to the broker; return the count."""
    from lensprint.worker.tasks import ANALYZE_IMAGE

    return _send_tasks(ANALYZE_IMAGE, job_ids, broker_url)


def _send_tasks(task_name: str, ids: Iterable[int], broker_url: str) -> int:
    from lensprint.worker.celery_app import create_app

    app = create_app(broker_url)
    sent = 0
    try:
        with app.producer_or_acquire() as producer:
            for item_id in ids:
                app.send_task(task_name, args=[int(item_id)], producer=producer)
                sent += 1
    finally:
        app.close()  # the reaper calls this again and again: do not leak connections
    return sent


# --- follow-up sensor-fingerprint comparisons (worker.comparison_jobs) ---------------


def _missing(factory: sessionmaker[Session], file_ids: Select) -> list[int]:
    from lensprint.worker.comparison_jobs import files_missing_comparisons

    with factory() as session:
        return files_missing_comparisons(session, file_ids)


def _broker_location(broker_url: str) -> str:
    """The broker's scheme, host and port, without any user or password in the URL."""
    parts = urlsplit(broker_url)
    host = parts.hostname or ""
    return f"{parts.scheme}://{host}" + (f":{parts.port}" if parts.port else "")


class _NoProgress:
    """What :func:`take_missing_comparisons` tells when no one shows its progress:
    the methods of :class:`~lensprint.plugin.progress.ComparisonProgress`, doing
    nothing."""

    def started(self, total: int, awaiting: str) -> None:
        pass

    def compared(self, done: int, detail: str = "", *, event: bool = False) -> None:
        pass


def take_missing_comparisons(database_url: str, factory: sessionmaker[Session],
                             file_ids: Select, broker_url: str | None, *,
                             processes: int | None = None, poll_interval_s: float = 0.5,
                             settings: RedeliverySettings | None = None,
                             progress: ComparisonProgress | None = None) -> list[int]:
    """Have the workers compute the PCEs that files among ``file_ids`` lack against the
    current fingerprint builds (units enrolled or extended after their analysis).

    Embedded (no broker): in local worker processes, until done. With a broker: one
    ``lensprint.compare_units`` task per file, then this polls the database until
    nothing is missing, sending the tasks of files still missing once more when
    nothing has moved for ``stale_after_s`` (a lost message), and gives up after a
    second such wait (a file the workers could not read again, or no worker
    running: up to twice ``LENSPRINT_STALE_AFTER``).  ``progress``
    (:class:`~lensprint.plugin.progress.ComparisonProgress`) is told what is
    awaited, in one line, and each file compared.

    Returns
    -------
    list of int
        The files that still lack a comparison (scoring computes those itself, or
        records why it could not).
    """
    missing = _missing(factory, file_ids)
    if not missing:
        return []
    total = len(missing)
    progress = progress if progress is not None else _NoProgress()
    if not broker_url:
        progress.started(total, f"computing the sensor-fingerprint comparisons of {total} "
                                "files with units enrolled or extended since their "
                                "analysis, in local worker processes")
        LocalWorkerPool(database_url, processes=processes).compare(missing)
        left = _missing(factory, file_ids)
        progress.compared(total - len(left), "done", event=True)
        return left
    from lensprint.worker.tasks import COMPARE_UNITS

    settings = settings or RedeliverySettings.from_env()
    _send_tasks(COMPARE_UNITS, missing, broker_url)
    progress.started(total, (
        f"waiting for Celery workers at {_broker_location(broker_url)} to compute the "
        f"sensor-fingerprint comparisons of {total} files (task {COMPARE_UNITS}); with "
        f"no progress for {settings.stale_after_s} s the tasks are sent once more, and "
        "after a second such wait this command computes them itself"))
    resent = False
    last_change = time.monotonic()
    while True:
        time.sleep(poll_interval_s)
        now_missing = _missing(factory, file_ids)
        if not now_missing:
            progress.compared(total, "done", event=True)
            return []
        if len(now_missing) < len(missing):
            missing, last_change = now_missing, time.monotonic()
            progress.compared(total - len(missing))
        elif time.monotonic() - last_change > settings.stale_after_s:
            if resent:
                log.warning("%d files still lack sensor fingerprint comparisons after the "
                            "workers' second try", len(now_missing))
                progress.compared(total - len(now_missing), (
                    f"no worker took the {len(now_missing)} files left: computing "
                    "them here"), event=True)
                return now_missing
            _send_tasks(COMPARE_UNITS, now_missing, broker_url)
            resent, last_change = True, time.monotonic()
            progress.compared(total - len(now_missing), (
                f"no progress for {settings.stale_after_s} s: the tasks of "
                f"{len(now_missing)} files sent once more"), event=True)
