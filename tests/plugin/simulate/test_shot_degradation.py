"""Defocus, shake and JPEG loss of the street shots."""

import cv2
import numpy as np
import pytest

from lensprint.plugin.simulate.shot_degradation import degrade_shot, motion_kernel


@pytest.mark.parametrize("length, angle", [(1.0, 0.0), (2.5, 0.4), (3.0, 1.6)])
def test_motion_kernel_is_normalised_and_as_long_as_asked(length, angle):
    kernel = motion_kernel(length, angle)
    assert kernel.sum() == pytest.approx(1.0, abs=1e-5)
    assert kernel.min() >= 0
    rows, cols = np.nonzero(kernel > 0)
    extent = np.hypot(np.ptp(rows), np.ptp(cols))
    assert extent <= length + 1.5


def test_degradation_is_seeded_and_softens_edges():
    image = np.zeros((120, 160, 3), np.uint8)
    image[:, 80:] = 200
    first, applied = degrade_shot(np.random.default_rng(3), image)
    again, _ = degrade_shot(np.random.default_rng(3), image)
    assert np.array_equal(first, again)
    assert first.shape == image.shape and first.dtype == np.uint8
    assert 70 <= applied["jpeg_quality"] <= 95
    assert 0.3 <= applied["defocus_sigma_px"] <= 1.0
    step = np.abs(np.diff(cv2.cvtColor(first, cv2.COLOR_RGB2GRAY).astype(float), axis=1))
    assert step.max() < 200  # the sharp step is spread over more than one pixel
