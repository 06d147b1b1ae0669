"""The HVS measures: normalised absolute and mean square error after Nill's band-pass.

Avcibas, Sankur and Sayood ("Statistical evaluation of image quality
measures", J. Electronic Imaging 11(2), 2002, doi:10.1117/1.1455011) weigh
the image by a model of the human visual system, U{C} = IDCT(H(rho) DCT(C))
with H Nill's band-pass contrast sensitivity (N. B. Nill, IEEE Trans. Commun.
33(6), 1985; :func:`hvs_band_pass`), and compare U{C} with U{Ĉ}
(:func:`_hvs_ratios`).  The transforms are products with the orthonormal
DCT-II matrix, limited to the first HVS_BAND_LIMIT coefficients; DCT(Ĉ) is
DCT(C) times the denoiser's gain (:mod:`lensprint.worker.analysis.kharrazi.iqm_denoise`).
Notation as in :mod:`lensprint.worker.analysis.kharrazi.iqm_features`.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from lensprint.worker.analysis.kharrazi.iqm_denoise import _denoise_dct_gain
from lensprint.worker.analysis.kharrazi.iqm_tiling import _BATCH_STRIP_PIXELS, _STRIP_ROWS
from lensprint.worker.analysis.kharrazi.scratch_buffers import _Scratch

#: The HVS measures keep the DCT coefficients with both indices below this.
#: Beyond it H(rho) is below 1e-4 of its peak and H (1 - denoiser gain) below
#: 0.5 % of its peak; against the full transform both ratios moved by at most
#: 1e-5 (relative) on a 1600x1200 photograph and on white noise, below the
#: float32 noise of the rest.  The transforms shrink to thin matrix products.
HVS_BAND_LIMIT = 96


def hvs_band_pass(rho: np.ndarray) -> np.ndarray:
    """Nill's band-pass contrast sensitivity model H(rho), as used by Avcibas et al.

    H(rho) = 0.05 exp(rho^0.554) for rho < 7, exp(-9 |log10 rho - log10 9|^2.3)
    otherwise (N. B. Nill, IEEE Trans. Commun. 33(6), 1985).
    """
    rho = np.asarray(rho, dtype=np.float64)
    low = 0.05 * np.exp(np.power(rho, 0.554))
    with np.errstate(divide="ignore"):
        high = np.exp(-9.0 * np.power(np.abs(np.log10(np.maximum(rho, 7.0) / 9.0)), 2.3))
    return np.where(rho < 7.0, low, high)


@lru_cache(maxsize=4)
def _dct_basis(length: int, n_coefficients: int) -> np.ndarray:
    """First ``n_coefficients`` rows of the orthonormal DCT-II matrix of size
    ``length`` (float32), so X = A C A'^T and C = A^T X A' on that band."""
    k = np.arange(n_coefficients, dtype=np.float64)[:, None]
    n = np.arange(length, dtype=np.float64)[None, :]
    basis = np.sqrt(2.0 / length) * np.cos(np.pi * k * (2.0 * n + 1.0) / (2.0 * length))
    basis[0] /= np.sqrt(2.0)
    return basis.astype(np.float32)


@lru_cache(maxsize=4)
def _hvs_weights(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """H on the retained DCT band, and H times (1 - denoiser gain) for the
    difference image.

    rho = sqrt(u^2 + v^2) with u, v the DCT indices, the literal reading of
    Avcibas et al. (they give no viewing distance to turn indices into cycles
    per degree), so the weighting keeps the coarse structure of the image.
    """
    u = np.arange(min(rows, HVS_BAND_LIMIT), dtype=np.float64)[:, None]
    v = np.arange(min(cols, HVS_BAND_LIMIT), dtype=np.float64)[None, :]
    weights = hvs_band_pass(np.sqrt(u * u + v * v)).astype(np.float32)
    gain = _denoise_dct_gain(rows)[: u.size, None] * _denoise_dct_gain(cols)[None, : v.size]
    return weights, weights * (np.float32(1.0) - gain)


@lru_cache(maxsize=4)
def _folded_basis(length: int, n_coefficients: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The band-limited DCT basis split by the parity of the index k, on the
    first half of the samples (rows of even k are symmetric about the middle
    sample, rows of odd k antisymmetric, so the other half adds nothing new).

    Returns (even rows, odd rows) on samples 0..length//2-1 and, for odd
    lengths, the middle sample's column (else an empty column), all
    contiguous float32.
    """
    basis = _dct_basis(length, n_coefficients)
    half = length // 2
    middle = basis[:, half : half + 1] if length % 2 else basis[:, :0]
    return (np.ascontiguousarray(basis[0::2, :half]), np.ascontiguousarray(basis[1::2, :half]),
            np.ascontiguousarray(middle))


def _hvs_ratios(planes: np.ndarray, scratch: _Scratch) -> tuple[np.ndarray, np.ndarray]:
    """Per plane, (sum |U{C}-U{Ĉ}| / sum |U{C}|, sum |U{C}-U{Ĉ}|^2 / sum |U{C}|^2).

    ``planes`` is a (P, rows, cols) float32 stack (the channels of every
    tile); returns two float64 arrays of P ratios.  The transforms of all
    planes run as batched matrix products (a 256-px tile alone makes products
    too small to keep the processor busy).

    DCT(Ĉ) = gain * DCT(C) exactly
    (:func:`~lensprint.worker.analysis.kharrazi.iqm_denoise._denoise_dct_gain`), so the
    difference image needs no transform of its own; the L2 ratio follows from
    Parseval, the L1 ratio from the two band-limited inverse transforms.

    The inverse transform's long product (over the image columns) is folded:
    rows of the basis with even index k are symmetric about the middle
    column, odd ones antisymmetric: with P the even-k and Q the odd-k part
    of a row on columns m < M/2, the row holds P + Q at m and P - Q at
    M-1-m, so sum |U| = sum |P - Q| + sum |P + Q| from half-width products
    (half the multiply-adds).  It runs a strip of about _BATCH_STRIP_PIXELS at a
    time (the rows of all planes end to end) so that each product is summed
    while in cache.
    """
    n_planes, rows, cols = planes.shape
    weights, difference_weights = _hvs_weights(rows, cols)
    coefficients = _band_coefficients(planes, *weights.shape, scratch)
    # The work arrays below come from the thread's pool (fresh ones cost their
    # first-touch page faults, some 1,300 pages per call measured at 12 MP).
    band_shape = coefficients.shape
    filtered = np.multiply(weights, coefficients, out=scratch("hvs_filtered", band_shape))
    filtered_difference = np.multiply(difference_weights, coefficients,
                                      out=scratch("hvs_filtered_difference", band_shape))
    squares = scratch("hvs_squares", band_shape, np.float64)
    square_ratio = _safe_ratio(
        np.square(filtered_difference, out=squares, dtype=np.float64).sum(axis=(1, 2)),
        np.square(filtered, out=squares, dtype=np.float64).sum(axis=(1, 2)))
    even, odd, middle = _folded_basis(cols, weights.shape[1])
    half = cols // 2
    total_rows = n_planes * rows
    strip_rows = max(_STRIP_ROWS, _BATCH_STRIP_PIXELS // max(half, 1))
    norms = []
    for band in (filtered_difference, filtered):
        # The inverse down the columns, split by the parity of the column index k.
        left_even = _band_idct_rows(band[:, :, 0::2], rows, scratch, "even").reshape(
            total_rows, -1)
        left_odd = _band_idct_rows(band[:, :, 1::2], rows, scratch, "odd").reshape(
            total_rows, -1)
        totals = np.zeros(n_planes)
        if middle.size:
            middle_values = left_even @ middle[0::2] + left_odd @ middle[1::2]
            totals += np.abs(middle_values.reshape(n_planes, rows)).sum(axis=1,
                                                                        dtype=np.float64)
        for start in range(0, total_rows, strip_rows):
            n = min(strip_rows, total_rows - start)
            p = np.matmul(left_even[start : start + n], even,
                          out=scratch("hvs_even", (strip_rows, half))[:n])
            q = np.matmul(left_odd[start : start + n], odd,
                          out=scratch("hvs_odd", (strip_rows, half))[:n])
            # cv2.norm forms |p - q| and sums it in one pass (float64 sums),
            # plane by plane of the strip.
            segments = [(plane, max(start, plane * rows) - start,
                         min(start + n, (plane + 1) * rows) - start)
                        for plane in range(start // rows, (start + n - 1) // rows + 1)]
            for plane, first, last in segments:
                totals[plane] += cv2.norm(p[first:last], q[first:last], cv2.NORM_L1)
            np.negative(q, out=q)
            for plane, first, last in segments:
                totals[plane] += cv2.norm(p[first:last], q[first:last], cv2.NORM_L1)
        norms.append(totals)
    return _safe_ratio(norms[0], norms[1]), square_ratio


def _band_coefficients(planes: np.ndarray, n_rows: int, n_cols: int,
                       scratch: _Scratch) -> np.ndarray:
    """The orthonormal 2-D DCT-II coefficients (u < n_rows, v < n_cols) of each
    plane of a (P, rows, cols) float32 stack, (P, n_rows, n_cols) float32.

    Even-sided planes go through OpenCV's FFT-based transform (even sizes
    only): at 256 px it costs about 0.8 of the folded band-limited products of
    :func:`_band_dct`, which take the odd-sided ones.  Both are the same
    orthonormal DCT-II and differ by float32 rounding (about 1e-6 of the
    largest coefficient).  OpenCV's 2-D transform is its 1-D transform along
    the rows and then down the columns, so the rows are transformed
    (``DCT_ROWS``) and only the band's n_cols columns are then transformed,
    as rows of their transpose: the same coefficients (bit for bit, measured)
    for 0.8 of the time at 256 px, the other columns' transforms being dropped.
    """
    rows, cols = planes.shape[1:]
    if rows % 2 or cols % 2:
        return _band_dct(_band_dct(planes, n_rows, axis=1), n_cols, axis=2)
    out = scratch("hvs_coefficients", (planes.shape[0], n_rows, n_cols))
    along_rows = scratch("hvs_dct", (rows, cols))
    band_columns = scratch("hvs_dct_columns", (n_cols, rows))
    down_columns = scratch("hvs_dct_down", (n_cols, rows))
    for plane, coefficients in zip(planes, out, strict=True):
        cv2.dct(plane, dst=along_rows, flags=cv2.DCT_ROWS)
        np.copyto(band_columns, along_rows[:, :n_cols].T)
        cv2.dct(band_columns, dst=down_columns, flags=cv2.DCT_ROWS)
        coefficients[...] = down_columns[:, :n_rows].T
    return out


def _band_dct(values: np.ndarray, n_coefficients: int, axis: int) -> np.ndarray:
    """The first ``n_coefficients`` orthonormal DCT-II coefficients of a
    (P, rows, cols) float32 stack along ``axis`` (1: down the columns, 2:
    along the rows), from folded products.

    Rows of the basis with even index k are symmetric about the middle
    sample and odd ones antisymmetric (:func:`_folded_basis`), so the even
    coefficients are those of the first half plus the mirrored second half
    and the odd ones of their difference: half the multiply-adds of the
    direct product.
    """
    length = values.shape[axis]
    even, odd, middle = _folded_basis(length, n_coefficients)
    half = length // 2
    if axis == 1:
        first, mirrored = values[:, :half], values[:, : length - half - 1 : -1]
    else:
        first, mirrored = values[:, :, :half], values[:, :, : length - half - 1 : -1]
    shape = list(values.shape)
    shape[axis] = n_coefficients
    out = np.empty(shape, np.float32)
    if axis == 1:
        out[:, 0::2] = np.matmul(even, first + mirrored)
        out[:, 1::2] = np.matmul(odd, first - mirrored)
        if middle.size:
            out += middle[None] * values[:, half : half + 1]
    else:
        out[:, :, 0::2] = np.matmul(first + mirrored, even.T)
        out[:, :, 1::2] = np.matmul(first - mirrored, odd.T)
        if middle.size:
            out += values[:, :, half : half + 1] * middle[:, 0]
    return out


def _band_idct_rows(band: np.ndarray, length: int, scratch: _Scratch, tag: str) -> np.ndarray:
    """A^T band for a (P, n_coefficients, cols) stack of DCT-II coefficients
    down the columns, A the band-limited basis of :func:`_dct_basis`: the
    inverse transform down the columns, (P, length, cols) float32, in the work
    array of ``scratch`` named by ``tag`` (valid until the next call with it).

    Folded as in :func:`_band_dct`: with E from the even-k rows and O from the
    odd-k rows on the first half of the samples, sample m is E + O and sample
    length-1-m is E - O.
    """
    even, odd, middle = _folded_basis(length, band.shape[1])
    half = length // 2
    n_planes, _, n_cols = band.shape
    from_even = np.matmul(even.T, band[:, 0::2],
                          out=scratch("idct_from_even", (n_planes, even.shape[1], n_cols)))
    from_odd = np.matmul(odd.T, band[:, 1::2],
                         out=scratch("idct_from_odd", (n_planes, odd.shape[1], n_cols)))
    out = scratch(f"idct_rows_{tag}", (n_planes, length, n_cols))
    np.add(from_even, from_odd, out=out[:, :half])
    np.subtract(from_even, from_odd, out=out[:, : length - half - 1 : -1])
    if middle.size:
        out[:, half] = np.matmul(middle[:, 0], band)
    return out


def _safe_ratio(numerator: np.ndarray, denominator: np.ndarray) -> np.ndarray:
    """numerator / denominator per plane, 0 where both images are black (nothing
    to compare)."""
    positive = denominator > 0.0
    return np.divide(numerator, denominator, out=np.zeros(numerator.shape), where=positive)
