"""Flat field or natural scene, judged from a crop's content."""


import numpy as np
import pytest
from sensor_units import expose, flat_scene, natural_scene, prnu_pattern
from shared_data import shared_path

from lensprint.worker.analysis.imagefile import decode_image
from lensprint.worker.analysis.prnu.reference_kind import is_flat_field

PHONES = shared_path("realdev", "prnu")


def _luma(rgb: np.ndarray) -> np.ndarray:
    return rgb.astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)


def test_seeded_wall_is_flat_and_textured_scene_is_not():
    rng = np.random.default_rng(7)
    pattern = prnu_pattern(rng, 200, 240)
    assert is_flat_field(_luma(expose(rng, flat_scene(rng, 200, 240), pattern)))
    assert not is_flat_field(_luma(expose(rng, natural_scene(rng, 200, 240), pattern)))
    assert not is_flat_field(np.zeros((64, 64), np.float32))


def test_real_phone_flats_and_naturals():
    if not PHONES.is_dir():
        pytest.skip(f"{PHONES} is absent (shared real photos)")
    for kind, expected in (("flat", True), ("natural", False)):
        path = sorted((PHONES / "Samsung_Galaxy_S3" / kind).glob("*.jpg"))[0]
        grey = _luma(decode_image(path.read_bytes()).rgb)  # the sensor's raster: 1836 rows
        assert is_flat_field(grey[400:1424, 1100:2124]) is expected
