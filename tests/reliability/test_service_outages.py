"""Services failing under a running batch: Redis restarted, PostgreSQL connections dropped.

Workers retry transient errors with backoff; the waiting ingest re-sends what a
restarted broker lost; the batch completes with every file stored once.
"""

from __future__ import annotations

import subprocess
import time

import psycopg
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
from services import RedisServer

pytestmark = [pytest.mark.services, pytest.mark.slow]

FAST = {"LENSPRINT_VISIBILITY_TIMEOUT": "4", "LENSPRINT_REAP_INTERVAL": "1",
        "LENSPRINT_STALE_AFTER": "5"}


def _finished(url: str) -> int:
    counts = job_counts(url)
    return counts["done"] + counts["failed"]


def test_redis_restarted_mid_batch(tmp_path, postgres_url):
    """Redis without persistence restarted mid-batch: every queued message is lost."""
    redis = RedisServer.start()
    root = tmp_path / "seized"
    photos = make_photos(root, 30, seed=31)
    env = cli_env(LENSPRINT_DATABASE_URL=postgres_url, LENSPRINT_BROKER_URL=redis.url, **FAST)
    assert run_cli("init", env=env).returncode == 0
    worker = LensprintProcess(["worker", "--processes", "2"], env, tmp_path / "worker.log")
    ingest = LensprintProcess(["ingest", str(root), "--case", "redis"], env,
                              tmp_path / "ingest.log")
    try:
        wait_until(lambda: _finished(postgres_url) >= 5, 120, "the batch to start", 0.05)
        redis.stop()
        lost_at = _finished(postgres_url)
        time.sleep(2)  # the worker and the ingest see the broker gone
        redis = RedisServer.start(port=redis.port)
        code = ingest.wait(180)
        assert code == 0, ingest.output() + worker.output()
    finally:
        ingest.stop()
        worker.stop()
        redis.stop()
    assert lost_at < len(photos)  # the restart really came mid-batch
    assert "Connection to broker lost" in worker.output() or \
        "Cannot connect to redis" in worker.output(), worker.output()
    books = read_books(postgres_url)
    books.assert_nothing_lost_nothing_twice(len(photos))
    assert books.status_counts()["done"] == len(photos)


def _terminate_backends(port: int, database: str) -> int:
    with psycopg.connect(f"host=127.0.0.1 port={port} user=postgres dbname=postgres",
                         autocommit=True) as conn:
        rows = conn.execute("SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
                            "WHERE datname = %s AND pid <> pg_backend_pid()",
                            (database,)).fetchall()
    return len(rows)


def test_postgres_connections_dropped_mid_batch(tmp_path, postgres_server, postgres_url):
    database = postgres_url.rsplit("/", 1)[1]
    root = tmp_path / "seized"
    photos = make_photos(root, 30, seed=32, size=(1280, 960))
    # Workers hold jobs inside their storing transaction while the connections drop, so
    # the drops are sure to hit running tasks (idle pooled ones are replaced unseen).
    hold = ClaimHold(tmp_path / "hold", at="store")
    redis = RedisServer.start()
    env = cli_env(LENSPRINT_DATABASE_URL=postgres_url, LENSPRINT_BROKER_URL=redis.url, **FAST,
                  **hold.env)
    try:
        assert run_cli("init", env=env).returncode == 0
        worker = LensprintProcess(["worker", "--processes", "2"], env, tmp_path / "worker.log")
        ingest = LensprintProcess(["ingest", str(root), "--case", "pg"], env,
                                  tmp_path / "ingest.log")
        try:
            wait_until(lambda: _finished(postgres_url) >= 5, 120, "the batch to start", 0.05)
            hold.engage_until_held()
            dropped_at = _finished(postgres_url)
            terminated = 0
            for _ in range(12):  # drop every connection of the database, again and again
                terminated += _terminate_backends(postgres_server.port, database)
                time.sleep(0.25)
            hold.release()
            code = ingest.wait(180)
            assert code == 0, ingest.output() + worker.output()
        finally:
            ingest.stop()
            worker.stop()
    finally:
        redis.stop()
    assert terminated > 0 and dropped_at < len(photos) - 5  # the drops came mid-batch
    books = read_books(postgres_url)
    books.assert_nothing_lost_nothing_twice(len(photos))
    assert books.status_counts()["done"] == len(photos)
    assert "Traceback" not in ingest.output()
    assert "retry: Retry in" in worker.output()  # the drops hit running tasks, which retried


def test_redis_server_helper_restarts_on_the_same_port():
    """The fault above is real: a restarted Redis has forgotten its messages."""
    redis = RedisServer.start()
    try:
        subprocess.run(["redis-cli", "-p", str(redis.port), "rpush", "celery", "x"],
                       check=True, capture_output=True)
        redis.stop()
        redis = RedisServer.start(port=redis.port)
        length = subprocess.run(["redis-cli", "-p", str(redis.port), "llen", "celery"],
                                check=True, capture_output=True, text=True).stdout.strip()
        assert length == "0"
    finally:
        redis.stop()
