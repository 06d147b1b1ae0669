"""Per-task time and memory limits really fire, in the local pool and in a Celery
``lensprint worker``; the batch goes on.

A 48-megapixel photo of lines is a legitimate but heavy file (seconds on a quiet
machine, and well over 1 GB of memory to analyse; the small photos about 0.05 s): under
a 1 s limit it fails with `time_limit`, under a 1000 MB address-space limit with
`memory_limit`, while the small photos of the same batch are analysed. (A 24-megapixel
photo was heavy enough until kharrazi-3's tiles cut the analysis's memory: it then
fitted in 1000 MB on some runs.)
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from cli_runner import run_cli
from evidence_folder import synthetic_jpeg
from faults import read_books
from worker_process import WorkerProcess

from lensprint.plugin import api

pytestmark = pytest.mark.slow


def _heavy_batch(root: Path, height: int, width: int, lines: int) -> Path:
    rng = np.random.default_rng(51)
    root.mkdir()
    image = np.full((height, width, 3), 128, np.uint8)
    for _ in range(lines):
        p1 = tuple(int(v) for v in rng.integers(0, height, 2))
        p2 = tuple(int(v) for v in rng.integers(0, height, 2))
        cv2.line(image, p1, p2, (int(rng.integers(0, 255)),) * 3, 5)
    ok, encoded = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])
    assert ok
    (root / "heavy.jpg").write_bytes(encoded.tobytes())
    for index in range(3):
        (root / f"small{index}.jpg").write_bytes(synthetic_jpeg(rng, 192, 144))
    return root


@pytest.fixture(scope="module")
def heavy_batch(tmp_path_factory):
    """48 MP: decodes within 1000 MB, then the analysis passes that limit."""
    return _heavy_batch(tmp_path_factory.mktemp("limits") / "seized", 6000, 8000, 60)


@pytest.fixture(scope="module")
def slow_batch(tmp_path_factory):
    """84 MP (under LENSPRINT_MAX_PIXELS' default) with 200 lines: on an idle machine
    the 48 MP photo was analysed within the 1 s limit, so the time-limit case needs a
    file that takes longer everywhere."""
    return _heavy_batch(tmp_path_factory.mktemp("slow") / "seized", 7000, 12000, 200)


def _batch(request, code: str) -> Path:
    return request.getfixturevalue("slow_batch" if code == "time_limit" else "heavy_batch")


def _outcome(url):
    return {path.rsplit("/", 1)[1]: (job.status.value, job.error_code)
            for path, job in read_books(url).by_path().items()}


SMALL_DONE = {f"small{i}.jpg": ("done", None) for i in range(3)}


LIMITS = [
    ("LENSPRINT_TASK_TIME_LIMIT", "1", "time_limit"),
    ("LENSPRINT_TASK_MEMORY_MB", "1000", "memory_limit"),
]


@pytest.mark.parametrize(("variable", "value", "code"), LIMITS)
def test_limit_fails_the_heavy_file_and_the_batch_goes_on(request, sqlite_url, monkeypatch,
                                                          variable, value, code):
    heavy_batch = _batch(request, code)
    monkeypatch.setenv(variable, value)
    api.init_database(sqlite_url)
    result = api.ingest([heavy_batch], "limits", database_url=sqlite_url, processes=2)
    assert result.status.finished
    assert _outcome(sqlite_url) == {"heavy.jpg": ("failed", code), **SMALL_DONE}
    heavy = read_books(sqlite_url).by_path()[str(heavy_batch / "heavy.jpg")]
    assert heavy.attempts == 1  # failed by the limit, not by a lost process
    if code == "time_limit":
        assert heavy.duration_s < 1 + 10  # stopped near the limit, not after the full run


@pytest.mark.parametrize(("variable", "value", "code"), LIMITS)
def test_celery_worker_limit_fails_the_heavy_file_and_the_batch_goes_on(
        request, postgres_url, redis_server, tmp_path, variable, value, code):
    heavy_batch = _batch(request, code)
    # The limit is the worker's own environment: Celery's soft time limit and the
    # pool child's address-space limit, not the ingesting machine's settings.
    env = {"LENSPRINT_DATABASE_URL": postgres_url, "LENSPRINT_BROKER_URL": redis_server.url}
    assert run_cli("init", env=env).returncode == 0
    worker = WorkerProcess(postgres_url, redis_server.url, tmp_path / "worker.log",
                           extra_env={variable: value})
    try:
        ingest = run_cli("ingest", str(heavy_batch), "--case", "limits", env=env, timeout=300)
        assert ingest.returncode == 0, ingest.stderr + worker.log()
    finally:
        worker.stop()
    assert _outcome(postgres_url) == {"heavy.jpg": ("failed", code), **SMALL_DONE}, worker.log()
    heavy = read_books(postgres_url).by_path()[str(heavy_batch / "heavy.jpg")]
    assert heavy.attempts == 1
    if code == "time_limit":
        assert heavy.duration_s < 1 + 10
