"""Tests of the removal of shared linear patterns (Chen et al. 2008)."""

import numpy as np

from lensprint.worker.analysis.prnu.linear_pattern import (
    remove_linear_pattern,
    wiener_dft,
    zero_mean_cfa,
)


def test_every_row_and_column_of_each_cfa_subgrid_has_zero_mean():
    rng = np.random.default_rng(3)
    pattern = rng.normal(0.0, 1.0, (40, 50)) + np.arange(50)[None, :] * 0.1 + 3.0
    pattern[0::2, 1::2] += 5.0
    out = zero_mean_cfa(pattern)
    for row_phase in (0, 1):
        for col_phase in (0, 1):
            grid = out[row_phase::2, col_phase::2]
            assert np.abs(grid.mean(axis=0)).max() < 1e-4
            assert np.abs(grid.mean(axis=1)).max() < 1e-4


def test_wiener_dft_removes_a_periodic_pattern_and_keeps_white_noise():
    rng = np.random.default_rng(4)
    noise = rng.normal(0.0, 1.0, (256, 256)).astype(np.float32)
    r, c = np.mgrid[0:256, 0:256]
    blocks = (((r % 8) == 0) | ((c % 8) == 0)).astype(np.float32)  # JPEG-grid-like
    blocks -= blocks.mean()
    filtered = wiener_dft(noise + blocks)
    # The grid's spectrum is a few strong peaks: it is shrunk away...
    assert abs(np.vdot(filtered, blocks)) < 0.15 * abs(np.vdot(noise + blocks, blocks))
    # ...while the white part, flat in the DFT, passes.
    assert np.corrcoef(filtered.ravel(), noise.ravel())[0, 1] > 0.9


def test_zero_pattern_stays_zero():
    assert not remove_linear_pattern(np.zeros((16, 16))).any()
