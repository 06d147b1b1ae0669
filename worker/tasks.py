"""Celery tasks: thin, explicitly named, idempotent; the work is in :mod:`jobs`."""

from __future__ import annotations

import logging
import os
import socket
from functools import cache

from celery.exceptions import SoftTimeLimitExceeded
from celery.signals import worker_process_init
from sqlalchemy import text
from sqlalchemy.exc import DBAPIError, OperationalError
from sqlalchemy.orm import Session, configure_mappers, sessionmaker

from lensprint.schema.database import make_engine, session_factory
from lensprint.worker.celery_app import app
from lensprint.worker.comparison_jobs import run_comparison
from lensprint.worker.jobs import run_job

ANALYZE_IMAGE = "lensprint.analyze_image"
COMPARE_UNITS = "lensprint.compare_units"
log = logging.getLogger(__name__)


@cache
def _factory() -> sessionmaker[Session]:
    return session_factory(make_engine())


@worker_process_init.connect
def _limit_process(**_kwargs) -> None:
    import resource

    from lensprint.worker.config import WorkerLimits
    from lensprint.worker.heap import keep_heap
    from lensprint.worker.threads import use_single_numeric_thread

    use_single_numeric_thread()
    keep_heap()
    # SQLAlchemy configures its mappers lazily, on the first query. Inside a task that
    # first query runs under Celery's soft time limit: on a loaded machine the limit
    # fired there and left this process's mappers broken for good, so every later
    # task failed and the batch never finished. Configure them here, before any task.
    import lensprint.schema.models  # noqa: F401  (every mapped class)

    configure_mappers()
    limit_mb = WorkerLimits.from_env().memory_limit_mb
    if limit_mb > 0:
        resource.setrlimit(resource.RLIMIT_AS, (limit_mb << 20, limit_mb << 20))
    _factory.cache_clear()  # a forked child must open its own connections
    _connect_once()


def _connect_once() -> None:
    """Open this process's first database connection before any task runs.

    The first connection also initialises the dialect (server version, type
    lookups: several round trips). Inside a task it ran under the soft time limit,
    which on a loaded machine fired there, outside any analysis. A database that is
    down now is not fatal: the task's own retries deal with it.
    """
    try:
        with _factory()() as session:
            session.execute(text("SELECT 1"))
    except (OperationalError, DBAPIError) as exc:
        log.warning("worker process start: database not reachable yet (%s)", exc.__class__.__name__)


@app.task(
    name=ANALYZE_IMAGE,
    bind=True,
    acks_late=True,
    # The soft time limit is meant for the analysis, where run_job turns it into the
    # file's `time_limit` failure. Raised anywhere else (claiming or storing on a
    # loaded machine) it would end the task with the job unfinished and its message
    # acknowledged, i.e. lost: such a job is tried again instead.
    autoretry_for=(OperationalError, DBAPIError, ConnectionError, SoftTimeLimitExceeded),
    retry_backoff=2,
    retry_backoff_max=60,
    retry_jitter=True,
    max_retries=10,
    ignore_result=True,
)
def analyze_image(self, job_id: int) -> str | None:
    """Analyse the evidence file of analysis job ``job_id`` (retried on database errors)."""
    worker = f"{socket.gethostname()}:{os.getpid()}"
    status = run_job(_factory(), int(job_id), worker)
    return status.value if status else None


@app.task(
    name=COMPARE_UNITS,
    acks_late=True,
    autoretry_for=(OperationalError, DBAPIError, ConnectionError),
    retry_backoff=2,
    retry_backoff_max=60,
    retry_jitter=True,
    max_retries=10,
    ignore_result=True,
)
def compare_units(file_id: int) -> int:
    """Store the sensor-fingerprint comparisons that analysed file ``file_id`` lacks
    (a unit enrolled or extended after its analysis); idempotent. A file that cannot
    be read again is logged and left to scoring, which records why."""
    from lensprint.worker.analysis.errors import AnalysisError

    try:
        return run_comparison(_factory(), int(file_id))
    except AnalysisError as exc:
        log.warning("file %s: follow-up comparison not taken: %s", file_id, exc)
        return 0
