"""Tests of the sensor crop and comparability of photo sizes."""

import numpy as np
import pytest

from lensprint.worker.analysis.prnu.geometry import CROP_SIZE, SensorCrop, crop_length


def test_crop_keeps_equal_margins():
    assert crop_length(3264, 1024) == 1024
    assert crop_length(1835, 1024) == 1023
    assert crop_length(600, 1024) == 600
    crop = SensorCrop.central(3264, 1836, 1024)
    assert (crop.crop_rows, crop.crop_cols) == (1024, 1024)
    assert crop.size_text == "1836x3264"
    assert SensorCrop.central(3264, 1836).crop_rows == CROP_SIZE
    with pytest.raises(ValueError, match="positive"):
        SensorCrop.central(0, 10)


def test_rotations_and_windows_follow_the_photo_orientation():
    crop = SensorCrop.central(301, 420, 100)
    assert (crop.crop_rows, crop.crop_cols) == (99, 100)
    assert crop.rotations_for(301, 420) == (0, 2)
    assert crop.rotations_for(420, 301) == (1, 3)
    assert crop.rotations_for(300, 420) == ()
    assert SensorCrop.central(64, 64, 32).rotations_for(64, 64) == (0, 2, 1, 3)
    # The central window of a rotated raster is the rotated central window.
    raster = np.arange(301 * 420).reshape(301, 420)
    rows, cols = crop.photo_window(301, 420)
    for k in (1, 2, 3):
        turned = np.rot90(raster, k)
        t_rows, t_cols = crop.photo_window(*turned.shape)
        np.testing.assert_array_equal(np.rot90(turned[t_rows, t_cols], -k), raster[rows, cols])
