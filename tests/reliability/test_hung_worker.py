"""A local worker frozen mid-analysis (as by a deadlock in native code) is killed at
the hard time limit, its job retried, and the batch finishes.

SIGSTOP freezes the child the way a hang inside OpenCV or libjpeg would: no
Python code runs in it, so its own soft-limit alarm cannot fire; only the parent,
which knows which job each child holds, can end it.
"""

from __future__ import annotations

import os
import signal

import cv2
import numpy as np
import pytest
from cli_runner import run_cli
from evidence_folder import synthetic_jpeg
from faults import LensprintProcess, cli_env, read_books, wait_until

from lensprint.schema.database import make_engine, session_factory
from lensprint.schema.jobs import AnalysisJob, JobStatus

pytestmark = pytest.mark.slow

SOFT_LIMIT_S = 15
HARD_LIMIT_S = SOFT_LIMIT_S + 15  # worker.local_pool._HARD_LIMIT_GRACE_S


def _running_worker_of(url: str, path: str) -> str | None:
    engine = make_engine(url)
    try:
        with session_factory(engine)() as session:
            job = session.query(AnalysisJob).filter_by(source_path=path).one_or_none()
            return job.worker if job is not None and job.status == JobStatus.RUNNING else None
    finally:
        engine.dispose()


def _pid_alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_frozen_child_is_killed_at_the_hard_limit_and_its_job_retried(tmp_path, sqlite_url):
    rng = np.random.default_rng(71)
    root = tmp_path / "seized"
    root.mkdir()
    image = np.full((2000, 3000, 3), 128, np.uint8)
    for _ in range(40):  # lines, so the analysis takes a few seconds, not a blink
        p1 = tuple(int(v) for v in rng.integers(0, 2000, 2))
        p2 = tuple(int(v) for v in rng.integers(0, 2000, 2))
        cv2.line(image, p1, p2, (int(rng.integers(0, 255)),) * 3, 4)
    ok, encoded = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])
    assert ok
    slow = root / "slow.jpg"
    slow.write_bytes(encoded.tobytes())
    for index in range(4):
        (root / f"small{index}.jpg").write_bytes(synthetic_jpeg(rng, 192, 144))

    env = cli_env(LENSPRINT_DATABASE_URL=sqlite_url,
                  LENSPRINT_TASK_TIME_LIMIT=str(SOFT_LIMIT_S))
    assert run_cli("init", env=env).returncode == 0
    ingest = LensprintProcess(["ingest", str(root), "--case", "hung", "--processes", "2"],
                              env, tmp_path / "ingest.log")
    frozen = None
    try:
        worker = wait_until(lambda: _running_worker_of(sqlite_url, str(slow)), 60,
                            "the slow file being analysed", 0.02)
        frozen = int(str(worker).rsplit(":", 1)[1])
        os.kill(frozen, signal.SIGSTOP)
        assert ingest.wait(HARD_LIMIT_S + 90) == 0, ingest.output()
    finally:
        if frozen is not None and _pid_alive(frozen):
            os.kill(frozen, signal.SIGKILL)
            pytest.fail(f"frozen worker {frozen} was left behind")
        if ingest.process.poll() is None:
            ingest.kill()

    books = read_books(sqlite_url)
    books.assert_nothing_lost_nothing_twice(5)
    jobs = books.by_path()
    assert all(job.status == JobStatus.DONE for job in jobs.values()), ingest.output()
    assert jobs[str(slow)].attempts == 2  # killed once, then analysed by a fresh child
    assert "exceeded the hard time limit" in ingest.output()
