"""Fingerprints and PCE: two seeded sensor units, and the real phones of realdev/prnu."""

from pathlib import Path

import numpy as np
import pytest
from sensor_units import expose, flat_scene, natural_scene, prnu_pattern
from shared_data import shared_path

from lensprint.worker.analysis.imagefile import decode_image
from lensprint.worker.analysis.prnu.fingerprint import (
    OrientedResidual,
    estimate_fingerprint,
    fingerprint_sums,
)
from lensprint.worker.analysis.prnu.geometry import SensorCrop
from lensprint.worker.analysis.prnu.pce import (
    FingerprintSpectrum,
    TestStatistic,
    compare,
    exact_pce,
    screen_pce,
)
from lensprint.worker.analysis.prnu.residual import crop_residual

ROWS, COLS, CROP = 300, 360, 256
PHONES = shared_path("realdev", "prnu")


@pytest.fixture(scope="module")
def two_units():
    """Fingerprints of two units (12 flat references each) and their patterns."""
    rng = np.random.default_rng(15)
    crop = SensorCrop.central(ROWS, COLS, CROP)
    units = {}
    for name in ("A", "B"):
        pattern = prnu_pattern(rng, ROWS, COLS)
        references = [OrientedResidual.turned(crop_residual(
            expose(rng, flat_scene(rng, ROWS, COLS), pattern), crop), 0) for _ in range(12)]
        units[name] = (pattern, FingerprintSpectrum.of(estimate_fingerprint(references), crop))
    return rng, crop, units


def _statistic(rng, crop, pattern, turns=0):
    photo = np.rot90(expose(rng, natural_scene(rng, ROWS, COLS), pattern), turns)
    return TestStatistic.of(crop_residual(np.ascontiguousarray(photo), crop), crop)


def test_natural_photo_matches_its_own_unit_only(two_units):
    rng, crop, units = two_units
    for name, (pattern, _) in units.items():
        statistic = _statistic(rng, crop, pattern)
        own = compare(statistic, units[name][1])
        other = compare(statistic, units["B" if name == "A" else "A"][1])
        assert own.pce >= 60 and own.exact and own.quarter_turns == 0
        assert other.pce < 20


def test_rotated_photo_is_turned_back_and_other_sizes_are_not_compared(two_units):
    rng, crop, units = two_units
    pattern, fingerprint = units["A"]
    for turns in (1, 2, 3):
        result = compare(_statistic(rng, crop, pattern, turns), fingerprint)
        assert result.pce >= 60 and (result.quarter_turns + turns) % 4 == 0
    smaller = expose(rng, natural_scene(rng, ROWS - 2, COLS), pattern[:-2])
    with pytest.raises(ValueError, match="not comparable"):
        crop_residual(smaller, crop)
    other_size = SensorCrop.central(ROWS - 2, COLS, CROP)
    statistic = TestStatistic.of(crop_residual(smaller, other_size), other_size)
    assert compare(statistic, fingerprint) is None


def test_screen_agrees_with_the_exact_pce_for_unrelated_pairs(two_units):
    rng, crop, units = two_units
    statistic = _statistic(rng, crop, units["A"][0])
    screened, exact = screen_pce(statistic, units["B"][1], 0), exact_pce(statistic,
                                                                         units["B"][1], 0)
    assert screened == pytest.approx(exact, rel=0.01, abs=0.05)


def test_saturated_pixels_carry_no_weight():
    rng = np.random.default_rng(5)
    crop = SensorCrop.central(64, 64, 64)
    scene = flat_scene(rng, 64, 64)
    scene[:10] = 300.0  # clipped to 255
    residual = crop_residual(expose(rng, scene, prnu_pattern(rng, 64, 64)), crop)
    numerator, denominator, count = fingerprint_sums([OrientedResidual.turned(residual, 0)])
    assert count == 1 and residual.saturated[:10].all()
    assert not numerator[:10].any() and not denominator[:10].any()
    assert (denominator[12:] > 0).all()
    with pytest.raises(ValueError, match="at least one"):
        fingerprint_sums([])


def _decode(path: Path) -> np.ndarray:
    return decode_image(path.read_bytes()).rgb  # the sensor's raster, as analysed


@pytest.mark.slow
def test_real_phones_natural_photo_matches_its_own_phone():
    if not PHONES.is_dir():
        pytest.skip(f"{PHONES} is absent (shared real photos)")
    phones = ("LG_D605", "Samsung_Galaxy_S3")
    crop = SensorCrop.central(1836, 3264, 1024)
    fingerprints = {}
    for phone in phones:
        flats = sorted((PHONES / phone / "flat").glob("*.jpg"))[:6]
        references = [OrientedResidual.turned(crop_residual(_decode(path), crop), 0)
                      for path in flats]
        fingerprints[phone] = FingerprintSpectrum.of(estimate_fingerprint(references), crop)
    natural = sorted((PHONES / "LG_D605" / "natural").glob("*.jpg"))[1]
    statistic = TestStatistic.of(crop_residual(_decode(natural), crop), crop)
    assert compare(statistic, fingerprints["LG_D605"]).pce >= 60
    assert compare(statistic, fingerprints["Samsung_Galaxy_S3"]).pce < 20
