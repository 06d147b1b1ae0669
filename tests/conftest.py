"""Fixtures shared by all tests: databases (SQLite and a real PostgreSQL) and Redis."""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # for `services` and test helpers

from services import PostgresServer, RedisServer
from shared_data import require_shared

_db_counter = itertools.count()


@pytest.fixture(scope="session")
def corpus() -> Path:
    """The shared real-camera corpus (tests using it skip when it is absent)."""
    return require_shared("corpus")


@pytest.fixture(scope="session")
def postgres_server():
    server = PostgresServer.start()
    yield server
    server.stop()


@pytest.fixture(scope="session")
def redis_server():
    server = RedisServer.start()
    yield server
    server.stop()


@pytest.fixture
def sqlite_url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'lensprint.db'}"


@pytest.fixture
def postgres_url(postgres_server) -> str:
    return postgres_server.create_database(f"lensprint_test_{next(_db_counter)}")


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request) -> str:
    """Each test using this runs on SQLite and on PostgreSQL."""
    if request.param == "sqlite":
        return request.getfixturevalue("sqlite_url")
    return request.getfixturevalue("postgres_url")
