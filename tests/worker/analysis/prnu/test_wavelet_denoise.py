"""Tests of the Lukáš et al. (2006) wavelet noise residual."""

import numpy as np
import pytest

from lensprint.worker.analysis.prnu.wavelet_denoise import noise_residual, shrinkage_residual


def test_residual_of_a_smooth_scene_is_its_noise():
    rng = np.random.default_rng(1)
    r, c = np.mgrid[0:200, 0:232]
    smooth = 120 + 40 * np.sin(c / 25.0) + 30 * np.cos(r / 31.0)
    noise = rng.normal(0.0, 2.0, smooth.shape)
    residual = noise_residual(smooth + noise)
    assert residual.shape == smooth.shape and residual.dtype == np.float32
    assert np.corrcoef(residual.ravel(), noise.ravel())[0, 1] > 0.8
    # The scene itself does not leak into the residual.
    assert abs(np.corrcoef(residual.ravel(), smooth.ravel())[0, 1]) < 0.05


def test_constant_channel_has_zero_residual_and_odd_sizes_keep_their_shape():
    residual = noise_residual(np.full((37, 53), 90.0))
    assert residual.shape == (37, 53)
    assert np.abs(residual).max() < 1e-3


def test_edges_are_not_taken_for_noise():
    step = np.zeros((128, 128))
    step[:, 64:] = 200.0
    residual = noise_residual(step)
    # The Wiener shrinkage keeps a strong edge in the denoised image: little of its
    # 200-level jump remains in the residual.
    assert np.abs(residual).max() < 20.0


def test_shrinkage_keeps_white_noise_and_rejects_input_of_wrong_rank():
    rng = np.random.default_rng(2)
    noise = rng.normal(0.0, 3.0, (64, 64)).astype(np.float32)
    kept = shrinkage_residual(noise, 9.0)
    assert np.corrcoef(kept.ravel(), noise.ravel())[0, 1] > 0.95
    with pytest.raises(ValueError, match="2-D"):
        noise_residual(np.zeros((4, 4, 3)))
