"""The analysis job's sensor-fingerprint comparisons (worker/unit_comparisons.py)."""

from __future__ import annotations

import numpy as np
import pytest
import sqlalchemy
from sensor_units import textured_jpeg

from lensprint.plugin import api
from lensprint.schema.database import make_engine, session_factory, transaction
from lensprint.schema.fingerprints import PrnuFingerprint
from lensprint.schema.registry import Camera
from lensprint.worker import unit_comparisons
from lensprint.worker.analysis.imagefile import decode_image
from lensprint.worker.analysis.prnu.blobs import pack, unpack
from lensprint.worker.analysis.prnu.geometry import SensorCrop
from lensprint.worker.analysis.prnu.pce import FingerprintSpectrum, TestStatistic, compare
from lensprint.worker.analysis.prnu.residual import crop_residual
from lensprint.worker.analysis.versions import PRNU_VERSION

ROWS, COLS = 256, 320


@pytest.fixture
def enrolled(sqlite_url):
    """Two units of a 320x256 sensor and one of another size, one build each."""
    api.init_database(sqlite_url)
    factory = session_factory(make_engine(sqlite_url))
    rng = np.random.default_rng(14)
    patterns = [rng.normal(0, 0.02, (ROWS, COLS)) for _ in range(2)]
    with transaction(factory) as session:
        for index, (rows, cols) in enumerate([(ROWS, COLS), (ROWS, COLS), (480, 640)]):
            camera = Camera(make="Canon", model="PowerShot A80", unit=f"u{index}",
                            display=f"Canon PowerShot A80 #u{index}", name_key=f"a80-u{index}")
            session.add(camera)
            session.flush()
            fingerprint = patterns[index] if index < 2 else rng.normal(0, 0.02, (rows, cols))
            session.add(PrnuFingerprint(
                camera_id=camera.id, algorithm_version=PRNU_VERSION, sensor_rows=rows,
                sensor_cols=cols, crop_rows=rows, crop_cols=cols, n_references=20, n_flat=20,
                fingerprint_blob=pack(fingerprint, "float16"), quality={}))
    return factory, rng, patterns


def test_comparisons_are_those_scoring_would_compute(enrolled):
    factory, rng, patterns = enrolled
    data = textured_jpeg(rng, patterns[0])
    rows = unit_comparisons.compare_with_units(factory, data, COLS, ROWS, 10**8)
    with factory() as session:
        blobs = dict(session.execute(sqlalchemy.select(PrnuFingerprint.id,
                                                       PrnuFingerprint.fingerprint_blob)).all())
    assert len(rows) == 2  # the 640x480 unit is not comparable
    crop = SensorCrop(ROWS, COLS, ROWS, COLS)
    statistic = TestStatistic.of(crop_residual(decode_image(data).rgb, crop), crop)
    for row in rows:
        expected = compare(statistic, FingerprintSpectrum.of(
            unpack(blobs[row.fingerprint_id]), crop))
        assert (row.pce, row.quarter_turns, row.exact) == (
            expected.pce, expected.quarter_turns, expected.exact)
    by_unit = sorted(rows, key=lambda r: r.fingerprint_id)
    assert by_unit[0].pce > 60 > by_unit[1].pce  # its own unit, not the other


def test_a_photo_of_no_enrolled_size_costs_no_decode(enrolled):
    factory, _, _ = enrolled
    # Not even a JPEG: comparability is decided from the analysed size alone.
    assert unit_comparisons.compare_with_units(factory, b"not decoded", 100, 80, 10**8) == []


def test_the_spectrum_cache_is_bounded_and_follows_the_current_builds(enrolled):
    factory, _, _ = enrolled
    with factory() as session:
        builds = unit_comparisons.current_builds(session)
    unbounded, none_kept = (unit_comparisons.FingerprintCache(2**30),
                            unit_comparisons.FingerprintCache(0))
    for build in builds:
        first = unbounded.spectrum(factory, build)
        assert unbounded.spectrum(factory, build) is first
        assert none_kept.spectrum(factory, build) is not none_kept.spectrum(factory, build)
    unbounded.keep_only(builds[:1])  # the others were replaced by newer builds
    assert list(unbounded._spectra) == [builds[0].id]


def test_the_cache_size_is_read_from_the_environment_at_process_start(monkeypatch):
    import subprocess
    import sys

    from lensprint.worker.config import fingerprint_cache_bytes_from_env

    monkeypatch.delenv("LENSPRINT_FINGERPRINT_CACHE_MB", raising=False)
    assert fingerprint_cache_bytes_from_env() == 512 << 20
    monkeypatch.setenv("LENSPRINT_FINGERPRINT_CACHE_MB", "0")
    assert fingerprint_cache_bytes_from_env() == 0
    for bad in ("-1", "lots"):
        monkeypatch.setenv("LENSPRINT_FINGERPRINT_CACHE_MB", bad)
        with pytest.raises(ValueError, match="LENSPRINT_FINGERPRINT_CACHE_MB"):
            fingerprint_cache_bytes_from_env()
    monkeypatch.setenv("LENSPRINT_FINGERPRINT_CACHE_MB", "48")
    shown = subprocess.run(
        [sys.executable, "-c", "from lensprint.worker import unit_comparisons as u; "
         "print(u.CACHE_LIMIT_BYTES, u._CACHE._limit)"],
        capture_output=True, text=True, check=True).stdout.split()
    assert shown == [str(48 << 20)] * 2
