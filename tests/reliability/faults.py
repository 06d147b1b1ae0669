"""Helpers of the reliability tests: batches of photos, real processes to kill, the books.

Everything here is real: files on disk, `lensprint` subprocesses in their own
process groups (so kill -9 takes the whole tree), and queries of the real database.
"""

from __future__ import annotations

import collections
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
from evidence_folder import synthetic_jpeg
from sqlalchemy import func, select
from worker_process import LensprintProcess  # noqa: F401  (re-exported for the tests)

from lensprint.schema.database import make_engine, session_factory
from lensprint.schema.evidence import CaseItem, EvidenceFile
from lensprint.schema.jobs import AnalysisJob, AnalysisWarning, JobStatus
from lensprint.schema.measurements import (
    DistortionEstimateRow,
    ExifRecordRow,
    ImageRecord,
    KharraziFeatureRow,
)

MEASUREMENT_TABLES = (ImageRecord, ExifRecordRow, DistortionEstimateRow, KharraziFeatureRow)


def make_photos(folder: Path, n: int, seed: int,
                size: tuple[int, int] = (192, 144)) -> list[Path]:
    """``n`` distinct JPEGs (seeded, small by default) in ``folder``, 10 per sub-folder.

    Tests that must catch jobs mid-analysis ask for a larger ``size``: a 192x144
    photo is analysed in a few milliseconds, too fast to be caught running.
    """
    rng = np.random.default_rng(seed)
    paths = []
    for index in range(n):
        path = folder / f"dir{index // 10:02d}" / f"IMG_{index:04d}.jpg"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(synthetic_jpeg(rng, *size))
        paths.append(path)
    return paths


def snapshot(root: Path) -> dict[Path, tuple[bytes, int, int]]:
    """Bytes, mtime and ctime (ns) of every file under ``root``: any write shows."""
    return {p: (p.read_bytes(), p.stat().st_mtime_ns, p.stat().st_ctime_ns)
            for p in sorted(root.rglob("*")) if p.is_file() and not p.is_symlink()}


def cli_env(**values: str) -> dict[str, str]:
    """The environment of a `lensprint` subprocess (no broker unless given)."""
    env = dict(os.environ)
    env.pop("LENSPRINT_BROKER_URL", None)
    env.update(values)
    return env


_HOOKS = Path(__file__).resolve().parent / "worker_hooks"


def _with_hooks(**values: str) -> dict[str, str]:
    path = os.pathsep.join(filter(None, (str(_HOOKS), os.environ.get("PYTHONPATH"))))
    return {"PYTHONPATH": path, **values}


def claim_barrier(folder: Path, processes: int) -> dict[str, str]:
    """Environment making ``processes`` worker processes each hold a job before any goes on.

    See ``worker_hooks/sitecustomize.py``: a precondition such as "both workers
    did some work" then holds by construction, not by the machine's timing.
    """
    folder.mkdir(parents=True, exist_ok=True)
    return _with_hooks(LENSPRINT_TEST_CLAIM_BARRIER=f"{folder}:{processes}")


class ClaimHold:
    """Makes worker processes keep the jobs they claim while engaged (test-only hook).

    ``engage_until_held()`` before a kill guarantees that the kill finds a job
    running (claimed and not finishable); ``release()`` lets work go on. With
    ``at="store"`` the job is held inside the transaction that stores its results,
    with its database connection in use.
    """

    _VARIABLES: ClassVar[dict[str, str]] = {"claim": "LENSPRINT_TEST_CLAIM_HOLD",
                                            "store": "LENSPRINT_TEST_STORE_HOLD"}

    def __init__(self, folder: Path, at: str = "claim") -> None:
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)
        self.env = _with_hooks(**{self._VARIABLES[at]: str(folder)})

    def _held(self) -> int:
        return len(list(self.folder.glob("held-*")))

    def engage_until_held(self, timeout: float = 120) -> None:
        before = self._held()
        (self.folder / "hold").touch()
        wait_until(lambda: self._held() > before, timeout, "a worker holding a claimed job")

    def release(self) -> None:
        (self.folder / "hold").unlink(missing_ok=True)


def wait_until(predicate: Callable[[], object], timeout: float, what: str,
               interval: float = 0.1) -> object:
    """Poll ``predicate`` until it returns something truthy (and return that)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@dataclass
class Books:
    """The evidence database's account of every job, file and stored row."""

    jobs: list[AnalysisJob]
    files: int
    items: list[tuple[str, int]]
    rows_per_file: dict[str, collections.Counter]
    warnings: list[tuple[int, str, str, str, int]]

    def status_counts(self) -> collections.Counter:
        return collections.Counter(JobStatus(j.status).value for j in self.jobs)

    def by_path(self) -> dict[str, AnalysisJob]:
        jobs = {j.file_id: j for j in self.jobs}
        return {path: jobs[file_id] for path, file_id in self.items}

    def assert_nothing_lost_nothing_twice(self, n_files: int) -> None:
        """Every file's job finished (done, or failed with a reason), each stored once."""
        assert self.files == n_files and len(self.jobs) == n_files
        assert len(self.items) == len(set(self.items)) == n_files
        for job in self.jobs:
            assert job.status in (JobStatus.DONE, JobStatus.FAILED), (job.id, job.status)
            if job.status == JobStatus.FAILED:
                assert job.error_code and job.error_reason, job.id
            else:
                assert job.error_code is None
        for table, counts in self.rows_per_file.items():
            assert all(c == 1 for c in counts.values()), (table, counts.most_common(3))
        done = {j.file_id for j in self.jobs if j.status == JobStatus.DONE}
        assert set(self.rows_per_file["lensprint_image_records"]) == done  # no lost write
        assert set(self.rows_per_file["lensprint_kharrazi_features"]) <= done
        job_of_file = {j.file_id: j.id for j in self.jobs}
        # notes are written with their job's results, replacing what an earlier
        # delivery of that job wrote: each belongs to the one job of its file
        assert all(job_of_file[w[0]] == w[4] for w in self.warnings)


def read_books(url: str) -> Books:
    """Read every job, file, item, measurement row and warning of the database."""
    engine = make_engine(url)
    try:
        with session_factory(engine)() as session:
            jobs = list(session.scalars(select(AnalysisJob).order_by(AnalysisJob.id)))
            files = session.scalar(select(func.count()).select_from(EvidenceFile))
            items = [tuple(r) for r in session.execute(
                select(CaseItem.source_path, CaseItem.file_id))]
            rows = {}
            for table in MEASUREMENT_TABLES:
                rows[table.__tablename__] = collections.Counter(
                    session.scalars(select(table.file_id)))
            warnings = [tuple(r) for r in session.execute(
                select(AnalysisWarning.file_id, AnalysisWarning.kind, AnalysisWarning.code,
                       AnalysisWarning.message, AnalysisWarning.job_id))]
            return Books(jobs, files, items, rows, warnings)
    finally:
        engine.dispose()


def job_counts(url: str) -> collections.Counter:
    """How many jobs are in each state right now."""
    engine = make_engine(url)
    try:
        with engine.connect() as connection:
            rows = connection.execute(
                select(AnalysisJob.status, func.count()).group_by(AnalysisJob.status))
            return collections.Counter({JobStatus(status).value: n for status, n in rows})
    finally:
        engine.dispose()
