"""Two `lensprint worker` processes (Celery, Redis) on one database: SQLite and PostgreSQL.

No "database is locked", no lost write: every file's job ends with its rows stored.
"""

from __future__ import annotations

import pytest
from cli_runner import run_cli
from faults import LensprintProcess, claim_barrier, cli_env, make_photos, read_books

pytestmark = [pytest.mark.services, pytest.mark.slow]


def test_two_celery_workers_share_one_database(tmp_path, database_url, redis_server):
    root = tmp_path / "seized"
    photos = make_photos(root, 32, seed=21)
    env = cli_env(LENSPRINT_DATABASE_URL=database_url, LENSPRINT_BROKER_URL=redis_server.url)
    assert run_cli("init", env=env).returncode == 0
    # The four worker processes each hold a job before any finishes one, so the
    # spread asserted below does not depend on how fast one process drains the queue.
    env |= claim_barrier(tmp_path / "barrier", 4)
    workers = [LensprintProcess(["worker", "--processes", "2"], env, tmp_path / f"w{i}.log")
               for i in range(2)]
    try:
        ingest = run_cli("ingest", str(root), "--case", "pair", env=env, timeout=240)
    finally:
        for w in workers:
            w.stop()
    logs = "".join(w.output() for w in workers)
    assert ingest.returncode == 0, ingest.stderr + logs
    assert "database is locked" not in logs
    assert "Traceback" not in logs, logs
    books = read_books(database_url)
    books.assert_nothing_lost_nothing_twice(len(photos))
    assert books.status_counts()["done"] == len(photos)
    hosts = {j.worker.rsplit(":", 1)[1] for j in books.jobs}
    assert len(hosts) == 4  # the work was spread over the processes of both workers
