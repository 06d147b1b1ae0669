"""The embedded default survives kill -9 of `lensprint ingest`; concurrent local workers.

The killed ingest's jobs stay `running` under the host:pid of dead processes;
running the same ingest again recognises them, requeues them and finishes the case
without a duplicate file, item, job or measurement.
"""

from __future__ import annotations

import pytest
from cli_runner import run_cli
from faults import (
    ClaimHold,
    LensprintProcess,
    claim_barrier,
    cli_env,
    job_counts,
    make_photos,
    read_books,
    snapshot,
    wait_until,
)

pytestmark = pytest.mark.slow


def test_ingest_killed_twice_then_resumed(tmp_path, sqlite_url):
    root = tmp_path / "seized"
    photos = make_photos(root, 30, seed=11, size=(960, 720))  # caught mid-analysis
    before = snapshot(root)
    # Before each kill the workers keep the jobs they claim: the kill is sure to find
    # jobs running (and others queued), however fast or loaded the machine.
    hold = ClaimHold(tmp_path / "hold")
    env = cli_env(LENSPRINT_DATABASE_URL=sqlite_url, **hold.env)
    assert run_cli("init", env=env).returncode == 0
    finished_before = 0
    for round_ in range(2):
        ingest = LensprintProcess(["ingest", str(root), "--case", "resume", "--processes", "2"],
                                  env, tmp_path / f"ingest{round_}.log")
        try:
            def mid_run(after=finished_before):
                counts = job_counts(sqlite_url)
                finished = counts["done"] + counts["failed"]
                return counts if finished >= after + 3 else None

            counts = wait_until(mid_run, 120, "analysis in progress", 0.05)
            hold.engage_until_held()
        finally:
            ingest.kill()
        finished_before = counts["done"] + counts["failed"]
        after_kill = job_counts(sqlite_url)
        hold.release()
        assert after_kill["running"] > 0  # held by processes that no longer exist
        assert after_kill["queued"] > 0  # the kill came mid-batch

    final = run_cli("ingest", str(root), "--case", "resume", "--processes", "2", env=env,
                    timeout=300)
    assert final.returncode == 0, final.stderr
    assert "0 new contents, 30 already in the case" in final.stdout
    assert "case resume: 30 files, 30 analysed, 0 failed, 0 waiting" in final.stdout
    books = read_books(sqlite_url)
    books.assert_nothing_lost_nothing_twice(len(photos))
    assert snapshot(root) == before


def test_two_local_workers_drain_one_queue_without_doing_a_job_twice(tmp_path, sqlite_url):
    """Two embedded `lensprint worker` processes on one SQLite queue: each job runs once."""
    root = tmp_path / "seized"
    photos = make_photos(root, 30, seed=12)
    env = cli_env(LENSPRINT_DATABASE_URL=sqlite_url)
    assert run_cli("init", env=env).returncode == 0
    queued = run_cli("ingest", str(root), "--case", "two", "--no-wait", env=env)
    assert queued.returncode == 0, queued.stderr
    # All four worker processes hold a job before any finishes one: "both did work"
    # then holds however fast one worker could drain the queue alone.
    env |= claim_barrier(tmp_path / "barrier", 4)
    workers = [LensprintProcess(["worker", "--processes", "2"], env, tmp_path / f"w{i}.log")
               for i in range(2)]
    try:
        codes = [w.wait(240) for w in workers]
    finally:
        for w in workers:
            w.stop()
    logs = "".join(w.output() for w in workers)
    assert codes == [0, 0], logs
    assert "database is locked" not in logs and "Traceback" not in logs
    books = read_books(sqlite_url)
    books.assert_nothing_lost_nothing_twice(len(photos))
    assert books.status_counts()["done"] == len(photos)
    assert all(j.attempts == 1 for j in books.jobs)  # no job claimed by both
    ran = [int(line.split("analysed ")[1].split()[0]) for line in logs.splitlines()
           if "analysed" in line]
    assert sum(ran) == len(photos) and min(ran) > 0, ran  # both did work, none twice
