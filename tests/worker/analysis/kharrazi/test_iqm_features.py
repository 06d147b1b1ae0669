"""Internals of the fast IQM implementation that the reference test cannot reach."""

import numpy as np
import pytest

from lensprint.worker.analysis.kharrazi import iqm_features, iqm_hvs, iqm_spectral, scratch_buffers


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_largest_matches_a_full_partition(seed):
    rng = np.random.default_rng(seed)
    # Few distinct values, so ties across rows and within rows are common.
    values = rng.integers(0, 20, (57, 41)).astype(np.float32)
    expected = np.sort(values.ravel())[-10:]
    np.testing.assert_array_equal(np.sort(iqm_features._largest(values, 10)), expected)


def test_repeated_calls_reuse_the_scratch_pool_without_changing_values():
    rng = np.random.default_rng(3)
    planes = [rng.integers(0, 256, (70, 90), dtype=np.uint8) for _ in range(3)]
    first = iqm_features.compute_image_quality_measures(planes)
    other = [rng.integers(0, 256, (96, 64), dtype=np.uint8) for _ in range(3)]
    iqm_features.compute_image_quality_measures(other)
    assert iqm_features.compute_image_quality_measures(planes) == first


def test_block_spectra_match_scipy_rfft2():
    import scipy.fft

    rng = np.random.default_rng(4)
    blocks = rng.standard_normal((3, 32, 5, 32)).astype(np.float32)
    real, imag = iqm_spectral._block_spectra(blocks, scratch_buffers._Scratch())
    expected = scipy.fft.rfft2(blocks.astype(np.float64), axes=(1, 3), norm="ortho")
    np.testing.assert_allclose(real, expected.real, atol=2e-5)
    np.testing.assert_allclose(imag, expected.imag, atol=2e-5)


@pytest.mark.parametrize("shape", [(40, 64), (45, 71), (200, 301)])
def test_folded_hvs_inverse_matches_the_direct_products(shape):
    rng = np.random.default_rng(5)
    channel = rng.integers(0, 256, shape).astype(np.float32)
    rows, cols = shape
    weights, difference_weights = iqm_hvs._hvs_weights(rows, cols)
    row_basis = iqm_hvs._dct_basis(rows, weights.shape[0])
    col_basis = iqm_hvs._dct_basis(cols, weights.shape[1])
    coefficients = (row_basis.astype(np.float64) @ channel @ col_basis.T.astype(np.float64))

    def l1(band_weights):
        return np.abs(row_basis.T.astype(np.float64) @ (band_weights * coefficients)
                      @ col_basis.astype(np.float64)).sum()

    absolute_ratio, _ = iqm_hvs._hvs_ratios(channel[None], scratch_buffers._Scratch())
    assert absolute_ratio[0] == pytest.approx(l1(difference_weights) / l1(weights), rel=1e-5)


@pytest.mark.parametrize("shape", [(256, 256), (40, 64), (45, 71), (64, 33)])
def test_band_coefficients_match_the_dct_basis_products(shape):
    # Even sides take cv2.dct, odd ones the folded products: both must be the
    # band of the orthonormal DCT-II.
    rng = np.random.default_rng(6)
    planes = rng.integers(0, 256, (2, *shape)).astype(np.float32)
    n_rows, n_cols = min(shape[0], iqm_hvs.HVS_BAND_LIMIT), min(shape[1], iqm_hvs.HVS_BAND_LIMIT)
    row_basis = iqm_hvs._dct_basis(shape[0], n_rows).astype(np.float64)
    col_basis = iqm_hvs._dct_basis(shape[1], n_cols).astype(np.float64)
    expected = row_basis @ planes.astype(np.float64) @ col_basis.T
    got = iqm_hvs._band_coefficients(planes, n_rows, n_cols, scratch_buffers._Scratch())
    np.testing.assert_allclose(got, expected, atol=2e-6 * np.abs(expected).max())


@pytest.mark.parametrize("shape", [(256, 256), (40, 64), (480, 640)])
def test_even_band_coefficients_are_opencvs_2d_dct_bit_for_bit(shape):
    # The band comes from cv2.dct along the rows and then down the band's
    # columns only; that is kharrazi-3's value only while OpenCV's 2-D DCT is
    # those two passes, which this pins.
    import cv2

    rng = np.random.default_rng(7)
    planes = rng.integers(0, 256, (3, *shape)).astype(np.float32)
    n_rows, n_cols = min(shape[0], iqm_hvs.HVS_BAND_LIMIT), min(shape[1], iqm_hvs.HVS_BAND_LIMIT)
    got = iqm_hvs._band_coefficients(planes, n_rows, n_cols, scratch_buffers._Scratch())
    expected = np.stack([cv2.dct(plane)[:n_rows, :n_cols] for plane in planes])
    np.testing.assert_array_equal(got, expected)
