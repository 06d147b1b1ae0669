"""kill -9 of `lensprint worker` (whole process group) mid-batch, three times in a row.

Redis broker, PostgreSQL, a waiting `lensprint ingest`: every item must end done or
failed-with-reason, each stored once (acks_late + idempotent tasks + the reaper).
"""

from __future__ import annotations

import pytest
from cli_runner import run_cli
from faults import (
    ClaimHold,
    LensprintProcess,
    cli_env,
    job_counts,
    make_photos,
    read_books,
    wait_until,
)

from lensprint.schema.jobs import JobStatus

pytestmark = [pytest.mark.services, pytest.mark.slow]

# Photos big enough (about 0.1 s of analysis each) that a kill finds jobs running.
MID_RUN_SIZE = (960, 720)

# Fast redelivery: Redis gives an unacknowledged task back after 4 s; the waiting
# ingest looks for jobs of dead workers every second.
FAST_REDELIVERY = {"LENSPRINT_VISIBILITY_TIMEOUT": "4", "LENSPRINT_REAP_INTERVAL": "1",
                   "LENSPRINT_STALE_AFTER": "30"}


def test_worker_killed_three_times_mid_batch(tmp_path, postgres_url, redis_server):
    photos = make_photos(tmp_path / "seized", 36, seed=7, size=MID_RUN_SIZE)
    (tmp_path / "seized" / "empty.jpg").write_bytes(b"")  # fails with its reason
    # Before each kill the workers are made to keep the jobs they claim, so the kill
    # is sure to find jobs running, however fast or loaded the machine.
    hold = ClaimHold(tmp_path / "hold")
    env = cli_env(LENSPRINT_DATABASE_URL=postgres_url, LENSPRINT_BROKER_URL=redis_server.url,
                  **FAST_REDELIVERY, **hold.env)
    assert run_cli("init", env=env).returncode == 0

    def start_worker(round_: int) -> LensprintProcess:
        return LensprintProcess(["worker", "--processes", "2"], env,
                                tmp_path / f"worker{round_}.log")

    worker = start_worker(0)
    ingest = LensprintProcess(["ingest", str(tmp_path / "seized"), "--case", "kills"], env,
                              tmp_path / "ingest.log")
    killed_running = []
    try:
        finished_before = 0
        for round_ in range(1, 4):
            def mid_batch(after=finished_before):
                counts = job_counts(postgres_url)
                finished = counts["done"] + counts["failed"]
                return counts if finished >= after + 3 else None

            counts = wait_until(mid_batch, 120, f"work in progress before kill {round_}", 0.05)
            hold.engage_until_held()
            # Counted before the kill: the held jobs cannot finish, and after it the
            # waiting ingest's reaper may already have given them back to the queue.
            killed_running.append(job_counts(postgres_url)["running"])
            worker.kill()
            finished_before = counts["done"] + counts["failed"]
            hold.release()
            worker = start_worker(round_)
        code = ingest.wait(180)
        assert code == 0, ingest.output() + worker.output()
    finally:
        ingest.stop()
        worker.stop()

    assert all(n > 0 for n in killed_running), killed_running  # jobs held by dead processes
    books = read_books(postgres_url)
    books.assert_nothing_lost_nothing_twice(len(photos) + 1)
    by_path = books.by_path()
    assert by_path[str(tmp_path / "seized" / "empty.jpg")].status == JobStatus.FAILED
    assert books.status_counts()["done"] == len(photos)
    assert max(j.attempts for j in books.jobs) >= 2  # killed jobs were redelivered
    assert "case kills: 37 files, 36 analysed, 1 failed, 0 waiting" in ingest.output()
