"""Follow-up comparisons for units enrolled or extended after the analysis
(worker/comparison_jobs.py), through the real local pool and a real Celery worker."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from cli_runner import run_cli
from sensor_units import textured_jpeg
from sqlalchemy import func, select
from worker_process import WorkerProcess

from lensprint.plugin import api
from lensprint.plugin.queueing import take_missing_comparisons
from lensprint.schema.database import make_engine, session_factory, transaction
from lensprint.schema.evidence import CaseItem
from lensprint.schema.fingerprints import FingerprintPce, PrnuFingerprint, UnitMatch
from lensprint.schema.registry import Camera
from lensprint.worker.analysis.imagefile import decode_image
from lensprint.worker.analysis.prnu.blobs import pack, unpack
from lensprint.worker.analysis.prnu.geometry import SensorCrop
from lensprint.worker.analysis.prnu.pce import FingerprintSpectrum, TestStatistic, compare
from lensprint.worker.analysis.prnu.residual import crop_residual
from lensprint.worker.analysis.versions import PRNU_VERSION
from lensprint.worker.comparison_jobs import files_missing_comparisons, run_comparison
from lensprint.worker.local_pool import LocalWorkerPool

ROWS, COLS = 256, 320
CASE = "after-enrolment"


def _analysed_case(tmp_path, database_url: str, broker_url: str | None = None):
    """A case analysed before any unit is enrolled: three photos of unit A's sensor,
    one of another unit of that size, one of a size no unit has."""
    rng = np.random.default_rng(1414)
    patterns = [rng.normal(0, 0.02, (ROWS, COLS)) for _ in range(2)]
    folder = tmp_path / "seized"
    folder.mkdir()
    for index in range(3):
        (folder / f"a{index}.jpg").write_bytes(textured_jpeg(rng, patterns[0]))
    (folder / "b0.jpg").write_bytes(textured_jpeg(rng, patterns[1]))
    (folder / "other-size.jpg").write_bytes(textured_jpeg(rng, rng.normal(0, 0.02, (200, 300))))
    api.init_database(database_url)
    result = api.ingest([folder], CASE, database_url=database_url, broker_url=broker_url or "",
                        processes=2)
    assert result.status.done == 5
    return folder, patterns


def _enroll(factory, name: str, pattern: np.ndarray) -> int:
    """A new fingerprint build of unit ``name`` (a unit enrolled or extended now)."""
    with transaction(factory) as session:
        camera = session.scalar(select(Camera).where(Camera.unit == name))
        if camera is None:
            camera = Camera(make="Canon", model="PowerShot A80", unit=name,
                            display=f"Canon PowerShot A80 #{name}", name_key=f"a80-{name}")
            session.add(camera)
            session.flush()
        build = PrnuFingerprint(
            camera_id=camera.id, algorithm_version=PRNU_VERSION, sensor_rows=ROWS,
            sensor_cols=COLS, crop_rows=ROWS, crop_cols=COLS, n_references=20, n_flat=20,
            fingerprint_blob=pack(pattern, "float16"), quality={})
        session.add(build)
        session.flush()
        return build.id


def _case_files(factory):
    with factory() as session:
        return {path.rsplit("/", 1)[1]: file_id for file_id, path in session.execute(
            select(CaseItem.file_id, CaseItem.source_path))}


def _pces(factory) -> dict[tuple[int, int], float]:
    with factory() as session:
        return {(row.file_id, row.fingerprint_id): row.pce
                for row in session.scalars(select(FingerprintPce))}


def _expected_pce(folder, name: str, blob: bytes) -> float:
    crop = SensorCrop(ROWS, COLS, ROWS, COLS)
    rgb = decode_image((folder / name).read_bytes()).rgb
    return compare(TestStatistic.of(crop_residual(rgb, crop), crop),
                   FingerprintSpectrum.of(unpack(blob), crop)).pce


@pytest.fixture
def engines():
    """Engines made by a test, disposed of after it (no connection left open)."""
    made = []

    def factory_of(url: str):
        made.append(make_engine(url))
        return session_factory(made[-1])

    yield factory_of
    for engine in made:
        engine.dispose()


def test_units_enrolled_after_the_analysis_are_compared_by_the_pool_once(tmp_path, sqlite_url,
                                                                         engines):
    folder, patterns = _analysed_case(tmp_path, sqlite_url)
    factory = engines(sqlite_url)
    files = _case_files(factory)
    assert _pces(factory) == {}  # nothing was enrolled when the case was analysed
    with factory() as session:
        assert files_missing_comparisons(session, list(files.values())) == []
    a, b = _enroll(factory, "A", patterns[0]), _enroll(factory, "B", patterns[1])
    case_files = select(CaseItem.file_id)
    with factory() as session:
        missing = files_missing_comparisons(session, case_files)
    # Every photo of the enrolled sensor size, not the one of another size.
    assert missing == sorted(v for k, v in files.items() if k != "other-size.jpg")

    summary = LocalWorkerPool(sqlite_url, processes=2).compare(missing)
    assert (summary.done, summary.failed) == (4, 0)
    stored = _pces(factory)
    assert set(stored) == {(files[n], build) for n in ("a0.jpg", "a1.jpg", "a2.jpg", "b0.jpg")
                           for build in (a, b)}
    with factory() as session:
        blobs = dict(session.execute(select(PrnuFingerprint.id,
                                            PrnuFingerprint.fingerprint_blob)).all())
        assert files_missing_comparisons(session, case_files) == []
    # The PCE scoring would compute itself, in the worker processes.
    for (file_id, build), pce in stored.items():
        name = next(n for n, i in files.items() if i == file_id)
        assert pce == _expected_pce(folder, name, blobs[build])
        assert (pce > 60) == ((name == "b0.jpg") == (build == b))
    # Idempotent: a second delivery stores nothing and reads no file.
    (folder / "a0.jpg").rename(tmp_path / "a0-moved.jpg")
    assert run_comparison(factory, files["a0.jpg"]) == 0
    assert LocalWorkerPool(sqlite_url, processes=1).compare(missing).done == 4
    assert _pces(factory) == stored

    # Unit A extended: its new build is compared by the workers before scoring,
    # so scoring reads no file itself; the photo whose evidence is gone fails with
    # its reason, and is the one file scoring tried to read.
    (tmp_path / "a0-moved.jpg").rename(folder / "a0.jpg")
    newer = _enroll(factory, "A", patterns[0])
    (folder / "a1.jpg").unlink()
    units = api.score_units(CASE, database_url=sqlite_url, broker_url="", processes=2)
    assert (units.units, units.compared, units.matched, units.failed, units.read_here) == \
        (2, 3, 3, 1, 1)
    now = _pces(factory)
    assert {k for k in now if k[1] == newer} == {(files[n], newer)
                                                 for n in ("a0.jpg", "a2.jpg", "b0.jpg")}
    with factory() as session:
        failed = session.scalar(select(UnitMatch).where(UnitMatch.file_id == files["a1.jpg"]))
    assert failed.status == "failed" and failed.reason


@pytest.mark.slow
def test_follow_up_comparisons_through_redis_and_postgres(tmp_path, postgres_url,
                                                          redis_server, engines):
    api.init_database(postgres_url)
    worker = WorkerProcess(postgres_url, redis_server.url, tmp_path / "worker.log")
    try:
        folder, patterns = _analysed_case(tmp_path, postgres_url, redis_server.url)
        factory = engines(postgres_url)
        build = _enroll(factory, "A", patterns[0])
        still_missing = take_missing_comparisons(postgres_url, factory, select(CaseItem.file_id),
                                                 redis_server.url, poll_interval_s=0.2)
        assert still_missing == [], worker.log()
        units = api.score_units(CASE, database_url=postgres_url, broker_url=redis_server.url)
    finally:
        worker.stop()
    assert (units.compared, units.matched, units.read_here) == (4, 3, 0)
    files = _case_files(factory)
    stored = _pces(factory)
    assert set(stored) == {(files[n], build) for n in ("a0.jpg", "a1.jpg", "a2.jpg", "b0.jpg")}
    with factory() as session:
        assert session.scalar(select(func.count()).select_from(FingerprintPce)) == 4
        blob = session.scalar(select(PrnuFingerprint.fingerprint_blob))
    assert stored[(files["a2.jpg"], build)] == _expected_pce(folder, "a2.jpg", blob)


def test_score_with_a_broker_and_no_worker_says_what_it_waits_for(tmp_path, sqlite_url,
                                                                  redis_server, engines):
    """The real command, a real Redis and no worker: ``score`` says in one line what it
    waits for and what it will do, shows each event, then computes the comparisons."""
    _, patterns = _analysed_case(tmp_path, sqlite_url)
    _enroll(engines(sqlite_url), "A", patterns[0])
    # A database of its own on the server: no later test's worker takes these tasks.
    broker = f"redis://127.0.0.1:{redis_server.port}/5"
    env = {"LENSPRINT_DATABASE_URL": sqlite_url, "LENSPRINT_BROKER_URL": broker,
           "LENSPRINT_STALE_AFTER": "2"}
    try:
        result = run_cli("score", "--case", CASE, env=env, timeout=120)
    finally:
        subprocess.run(["redis-cli", "-p", str(redis_server.port), "-n", "5", "flushdb"],
                       stdout=subprocess.DEVNULL, check=False)
    assert result.returncode == 0, result.stderr
    lines = result.stderr.splitlines()
    assert lines[0] == (
        f"waiting for Celery workers at redis://127.0.0.1:{redis_server.port} to compute the "
        "sensor-fingerprint comparisons of 4 files (task lensprint.compare_units); with no "
        "progress for 2 s the tasks are sent once more, and after a second such wait this "
        "command computes them itself")
    assert "comparing: 0/4, no progress for 2 s: the tasks of 4 files sent once more" in lines
    assert "comparing: 0/4, no worker took the 4 files left: computing them here" in lines
    assert "4 read again here" in result.stdout
