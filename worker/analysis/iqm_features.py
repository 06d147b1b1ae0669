"""The 13 image quality measures (IQMs) of Kharrazi, Sencar and Memon (ICIP 2004).

Kharrazi et al. take these from Avcibas, Memon and Sankur's steganalysis
("Steganalysis using image quality metrics", IEEE TIP 12(2), 2003,
doi:10.1109/TIP.2002.807363): each measure compares the image with a denoised
copy of itself, so it describes what the denoiser removes, i.e. the sensor noise
and the camera's sharpening.  Definitions follow Avcibas, Sankur and Sayood,
"Statistical evaluation of image quality measures", J. Electronic Imaging
11(2), 2002, doi:10.1117/1.1455011, with their multispectral extension (each
measure is the mean over the K colour channels unless it combines them per
pixel).  Choices those papers leave open are made here and named in the
docstrings; the constants below fix them.

Notation: C is a channel as float32 8-bit levels, Ĉ its denoised copy, N the
number of pixels, Γ the unitary 2-D DFT (``norm="ortho"``), M = |Γ| and φ its
phase.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

#: Denoiser: Gaussian low-pass, 3x3, sigma 0.5 px, as in Avcibas et al.'s
#: steganalysis.  Half-sample symmetric borders (OpenCV BORDER_REFLECT) make it
#: exactly diagonal in the DCT-II, which the HVS measures use.
DENOISE_KERNEL_PX = 3
DENOISE_SIGMA_PX = 0.5
DENOISE_BORDER = cv2.BORDER_REFLECT

#: r of the modified infinity norm: the r largest pixel deviations are averaged.
INFINITY_NORM_COUNT = 10

#: lambda of the spectral phase-magnitude error, lambda*phase + (1-lambda)*magnitude.
#: Avcibas et al. pick lambda to weigh the two terms commensurately; their value
#: belongs to their unnormalised DFT of 512x512 images and does not transfer to
#: the unitary DFT used here, so the terms are weighted equally.  On photographs
#: the magnitude term (levels^2) is then 10-100 times the phase term (rad^2).
SPECTRAL_PHASE_WEIGHT = 0.5

#: Side of the square blocks of the block-spectral measures (Avcibas et al.: 32).
BLOCK_SIZE_PX = 32

#: A DFT bin whose magnitude, in C or in Ĉ, is at most this fraction of C's
#: AC RMS has no meaningful phase: float32 rounding puts about 1e-6 of the RMS
#: into every bin, so below 1e-5 the phase would be noise; its phase error
#: counts as zero.  (Exactly zero bins, as in a constant image, are the common
#: case; real bins this small are rare.)
PHASE_MAGNITUDE_TOLERANCE = 1e-5


@dataclass(frozen=True)
class ImageQualityMeasures:
    """The 13 IQMs between an image and its denoised copy (channel means).

    Levels are 8-bit grey levels; ``_rad2`` is squared radians.  Every field is
    finite; identical images give 0 for the errors and 1 for the normalised
    cross-correlation.
    """

    mean_absolute_error_level: float
    mean_square_error_level2: float
    modified_infinity_norm_level: float
    normalised_cross_correlation: float
    czekanowski_correlation: float
    spectral_magnitude_error_level2: float
    spectral_phase_error_rad2: float
    spectral_phase_magnitude_error: float
    block_spectral_magnitude_error_level2: float
    block_spectral_phase_error_rad2: float
    block_spectral_phase_magnitude_error: float
    hvs_normalised_absolute_error: float
    hvs_normalised_mean_square_error: float


def denoise(channel: np.ndarray, dst: np.ndarray | None = None) -> np.ndarray:
    """The denoised copy Ĉ of a float32 channel (3x3 Gaussian, sigma 0.5 px),
    written into ``dst`` when given.

    Kept as float32, not rounded back to 8 bits: rounding would add its own
    quantisation noise to the difference being measured.
    """
    return cv2.GaussianBlur(
        channel, (DENOISE_KERNEL_PX, DENOISE_KERNEL_PX), DENOISE_SIGMA_PX,
        dst=dst, borderType=DENOISE_BORDER,
    )


@lru_cache(maxsize=8)
def _denoise_dct_gain(length: int) -> np.ndarray:
    """Frequency response of the 1-D denoising kernel on DCT-II index u.

    A symmetric kernel (w1, w0, w1) applied with half-sample symmetric borders
    is diagonal in the DCT-II (Martucci's symmetric convolution, IEEE TSP 42(5),
    1994): DCT(Ĉ)(u) = (w0 + 2 w1 cos(pi u / n)) DCT(C)(u).
    """
    kernel = cv2.getGaussianKernel(DENOISE_KERNEL_PX, DENOISE_SIGMA_PX)[:, 0]
    w1, w0 = kernel[0], kernel[1]
    return (w0 + 2.0 * w1 * np.cos(np.pi * np.arange(length) / length)).astype(np.float32)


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


#: The HVS measures keep the DCT coefficients with both indices below this.
#: Beyond it H(rho) is below 1e-4 of its peak and H (1 - denoiser gain) below
#: 0.5 % of its peak; against the full transform both ratios moved by at most
#: 1e-5 (relative) on a 1600x1200 photograph and on white noise, below the
#: float32 noise of the rest.  The transforms shrink to thin matrix products.
HVS_BAND_LIMIT = 96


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


def _hvs_ratios(channel: np.ndarray, scratch: _Scratch) -> tuple[float, float]:
    """(sum |U{C}-U{Ĉ}| / sum |U{C}|, sum |U{C}-U{Ĉ}|^2 / sum |U{C}|^2) of a channel.

    DCT(Ĉ) = gain * DCT(C) exactly (:func:`_denoise_dct_gain`), so the
    difference image needs no transform of its own; the L2 ratio follows from
    Parseval, the L1 ratio from the two band-limited inverse transforms.

    The inverse transform's long product (over the image columns) is folded:
    rows of the basis with even index k are symmetric about the middle
    column, odd ones antisymmetric: with P the even-k and Q the odd-k part
    of a row on columns m < M/2, the row holds P + Q at m and P - Q at
    M-1-m, so sum |U| = sum |P - Q| + sum |P + Q| from half-width products
    (half the multiply-adds).  It runs a strip of rows at a time so that each
    product is summed while in cache.
    """
    rows, cols = channel.shape
    weights, difference_weights = _hvs_weights(rows, cols)
    row_basis = _dct_basis(rows, weights.shape[0])
    coefficients = row_basis @ channel @ _dct_basis(cols, weights.shape[1]).T
    filtered = weights * coefficients
    filtered_difference = difference_weights * coefficients
    square_ratio = _safe_ratio(
        float(np.square(filtered_difference, dtype=np.float64).sum()),
        float(np.square(filtered, dtype=np.float64).sum()),
    )
    even, odd, middle = _folded_basis(cols, weights.shape[1])
    half = cols // 2
    p_strip = scratch("hvs_even", (_STRIP_ROWS, half))
    q_strip = scratch("hvs_odd", (_STRIP_ROWS, half))
    norms = []
    for band in (filtered_difference, filtered):
        left = row_basis.T @ band
        left_even = np.ascontiguousarray(left[:, 0::2])
        left_odd = np.ascontiguousarray(left[:, 1::2])
        total = float(np.abs(left @ middle).sum(dtype=np.float64)) if middle.size else 0.0
        for start in range(0, rows, _STRIP_ROWS):
            n = min(_STRIP_ROWS, rows - start)
            p = np.matmul(left_even[start : start + n], even, out=p_strip[:n])
            q = np.matmul(left_odd[start : start + n], odd, out=q_strip[:n])
            total += cv2.norm(p, q, cv2.NORM_L1)
            total += cv2.norm(p, np.negative(q, out=q), cv2.NORM_L1)
        norms.append(total)
    return _safe_ratio(norms[0], norms[1]), square_ratio


#: Rows of one strip in the strip-wise passes (per-pixel measures, HVS
#: inverse transforms, whole-image spectrum): the strip's temporaries stay in
#: the processor cache.  A multiple of BLOCK_SIZE_PX, so that strips start on
#: block boundaries (the per-pixel pass also takes the block means of C - Ĉ).
_STRIP_ROWS = 96
assert _STRIP_ROWS % BLOCK_SIZE_PX == 0

#: Block rows per strip of the block-spectral pass (4 x 32 rows).
_STRIP_BLOCK_ROWS = 4


class _Scratch:
    """Work arrays reused for every channel and strip, and from call to call
    in the same thread (:func:`_thread_scratch`).

    Fresh multi-megabyte temporaries cost their first-touch page faults each
    time (about a third of the run time when measured).  Each named buffer is
    one flat allocation, grown when a larger shape is asked for and handed out
    as a reshaped view, so the whole-image and the strip passes share memory.
    """

    def __init__(self) -> None:
        self._buffers: dict[tuple[str, np.dtype], np.ndarray] = {}

    def __call__(self, name: str, shape: tuple[int, ...], dtype=np.float32) -> np.ndarray:
        key = (name, np.dtype(dtype))
        size = math.prod(shape)
        if key not in self._buffers or self._buffers[key].size < size:
            self._buffers[key] = np.empty(size, dtype)
        return self._buffers[key][:size].reshape(shape)

    @property
    def nbytes(self) -> int:
        """Memory held by the pool."""
        return sum(buffer.nbytes for buffer in self._buffers.values())

    def clear(self) -> None:
        """Release every buffer."""
        self._buffers.clear()


#: A thread's pool is kept between calls (a worker analyses image after image
#: of similar sizes) unless it grew past this; 1600x1200 needs about 70 MB.
_SCRATCH_KEEP_BYTES = 256 * 2**20

_LOCAL = threading.local()


def _thread_scratch() -> _Scratch:
    """This thread's :class:`_Scratch` (created on first use)."""
    scratch = getattr(_LOCAL, "scratch", None)
    if scratch is None:
        scratch = _LOCAL.scratch = _Scratch()
    return scratch


def _unpack_ccs_column(packed: np.ndarray) -> np.ndarray:
    """The complex column of a 2-D DFT that OpenCV stores as a 1-D CCS vector
    (the real-valued columns 0 and, for even widths, the Nyquist one):
    [Re Y0, Re Y1, Im Y1, Re Y2, Im Y2, ..., (Re Y(n/2) if n is even)],
    completed by Hermitian symmetry Y(n-u) = conj Y(u)."""
    n = packed.size
    column = np.empty(n, np.complex64)
    column[0] = packed[0]
    n_pairs = (n - 1) // 2
    column[1 : 1 + n_pairs].real = packed[1 : 1 + 2 * n_pairs : 2]
    column[1 : 1 + n_pairs].imag = packed[2 : 2 + 2 * n_pairs : 2]
    if n % 2 == 0:
        column[n // 2] = packed[n - 1]
    column[n - n_pairs :] = np.conj(column[1 : 1 + n_pairs][::-1])
    return column


def _polar(spectrum: np.ndarray, tag: str, scratch: _Scratch) -> tuple[np.ndarray, np.ndarray]:
    """Magnitude and angle (``cv2.cartToPolar``, [0, 2 pi)) of a 2-D complex64
    array (any strides), as contiguous float32 arrays of its shape."""
    shape = spectrum.shape
    real, imag = scratch("real", shape), scratch("imag", shape)
    np.copyto(real, spectrum.real)
    np.copyto(imag, spectrum.imag)
    return cv2.cartToPolar(real, imag, magnitude=scratch(f"magnitude{tag}", shape),
                           angle=scratch(f"angle{tag}", shape))


def _bin_errors(
    polar: tuple[np.ndarray, np.ndarray],
    polar_hat: tuple[np.ndarray, np.ndarray],
    tolerance,
    view_shape: tuple[int, ...],
    scratch: _Scratch,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-bin (M - M̂)^2 and (φ - φ̂)^2, the phase difference wrapped to
    [0, pi] and counted as 0 where M or M̂ is at most ``tolerance``.

    The inputs are 2-D float32 arrays from :func:`_polar` (overwritten);
    ``view_shape`` is the shape under which ``tolerance`` broadcasts.  Both
    results are float32 arrays of ``view_shape``.
    """
    (magnitude, angle), (magnitude_hat, angle_hat) = polar, polar_hat
    shape = magnitude.shape
    magnitude_error = cv2.subtract(magnitude, magnitude_hat, dst=scratch("magnitude_error", shape))
    cv2.multiply(magnitude_error, magnitude_error, dst=magnitude_error)
    turn = cv2.absdiff(angle, angle_hat, dst=scratch("turn", shape))
    other_way = np.subtract(np.float32(2.0 * np.pi), turn, out=angle)
    phase_error = cv2.min(turn, other_way, dst=turn)
    cv2.multiply(phase_error, phase_error, dst=phase_error)
    smaller = cv2.min(magnitude, magnitude_hat, dst=angle_hat).reshape(view_shape)
    meaningful = np.greater(smaller, tolerance, out=scratch("meaningful", view_shape, bool))
    phase_error = phase_error.reshape(view_shape)
    np.multiply(phase_error, meaningful, out=phase_error)
    return magnitude_error.reshape(view_shape), phase_error


def _bin_error_sums(
    polar: tuple[np.ndarray, np.ndarray],
    polar_hat: tuple[np.ndarray, np.ndarray],
    tolerance: np.float32,
    scratch: _Scratch,
) -> tuple[float, float]:
    """The sums over all bins of :func:`_bin_errors` for one scalar tolerance,
    without writing the per-bin arrays out: ``cv2.norm`` forms the squared
    differences and the masked sum of squares itself (float64 sums)."""
    (magnitude, angle), (magnitude_hat, angle_hat) = polar, polar_hat
    shape = magnitude.shape
    magnitude_sum = cv2.norm(magnitude, magnitude_hat, cv2.NORM_L2SQR)
    turn = cv2.absdiff(angle, angle_hat, dst=scratch("turn", shape))
    other_way = np.subtract(np.float32(2.0 * np.pi), turn, out=angle)
    phase_error = cv2.min(turn, other_way, dst=turn)
    smaller = cv2.min(magnitude, magnitude_hat, dst=angle_hat)
    meaningful = cv2.compare(smaller, float(tolerance), cv2.CMP_GT,
                             dst=scratch("meaningful_mask", shape, np.uint8))
    return magnitude_sum, cv2.norm(phase_error, cv2.NORM_L2SQR, mask=meaningful)


def _whole_spectral_errors(
    centred: np.ndarray, centred_hat: np.ndarray, mean_difference: float, scratch: _Scratch
) -> tuple[float, float]:
    """Per-bin means of (M - M̂)^2 and (φ - φ̂)^2 over the channel's unitary DFT.

    ``centred`` is C minus its mean, ``centred_hat`` Ĉ minus a constant;
    ``mean_difference`` the mean of C - Ĉ.  Centring keeps the large DC term
    from leaking float32 rounding into the other bins; the DC bin's magnitude
    error is then added exactly from the mean difference and its phase error
    is 0 (both means are >= 0).  A bin whose magnitude in either image is at
    most PHASE_MAGNITUDE_TOLERANCE of C's AC RMS (from Parseval) has no
    meaningful phase and adds no phase error.  The phase difference is wrapped
    to [0, pi]; angles come from ``cv2.cartToPolar`` (within 2e-4 rad of
    atan2, measured), far faster than numpy's atan2 and well below the phase
    differences being averaged.

    Both spectra come from ``cv2.dft`` (real input, OpenCV's packed CCS
    layout, the fastest transform at hand): columns 1..cols/2-1 of the half
    spectrum are Re/Im pairs of each row, read in place as complex numbers and
    processed a strip of rows at a time; columns 0 and cols/2 are 1-D CCS
    vectors (:func:`_unpack_ccs_column`).
    """
    rows, cols = centred.shape
    n_bins = rows * cols
    # Unnormalised spectra: sum |Y|^2 = N sum C^2, so the AC RMS of |Y| is
    # sqrt(sum C^2).
    tolerance = np.float32(PHASE_MAGNITUDE_TOLERANCE * np.sqrt(cv2.norm(centred, cv2.NORM_L2SQR)))
    spectra = [cv2.dft(image, dst=scratch(f"spectrum{index}", (rows, cols)))
               for index, image in enumerate((centred, centred_hat))]
    n_inner = (cols - 1) // 2
    inner = [s[:, 1 : 1 + 2 * n_inner].view(np.complex64) for s in spectra]
    magnitude_sum = phase_sum = 0.0
    for start in range(0, rows, _STRIP_ROWS):
        polar = [_polar(s[start : start + _STRIP_ROWS], str(i), scratch)
                 for i, s in enumerate(inner)]
        magnitude_part, phase_part = _bin_error_sums(*polar, tolerance, scratch)
        # Each inner column stands for itself and its mirror image.
        magnitude_sum += 2.0 * magnitude_part
        phase_sum += 2.0 * phase_part
    edge_columns = [0] + ([cols - 1] if cols % 2 == 0 else [])
    edges = [np.stack([_unpack_ccs_column(s[:, c]) for c in edge_columns]) for s in spectra]
    polar = [_polar(e, str(i), scratch) for i, e in enumerate(edges)]
    magnitude_error, phase_error = _bin_errors(*polar, tolerance, polar[0][0].shape, scratch)
    magnitude_sum += cv2.sumElems(magnitude_error)[0] - float(magnitude_error[0, 0])
    phase_sum += cv2.sumElems(phase_error)[0] - float(phase_error[0, 0])
    magnitude_sum = magnitude_sum / n_bins + n_bins * mean_difference**2
    return magnitude_sum / n_bins, phase_sum / n_bins


def _block_spectral_errors(
    centred: np.ndarray, centred_hat: np.ndarray, mean_differences: np.ndarray, scratch: _Scratch
) -> tuple[np.ndarray, np.ndarray]:
    """Per-bin means of (M - M̂)^2 and (φ - φ̂)^2 of each block's own unitary DFT.

    The blocks are the full BLOCK_SIZE_PX squares of the channel, partial
    ones at the right and bottom edges left out, in row-major order; the
    inputs are C and Ĉ, each less the same constant, and the block means of
    C - Ĉ (n block rows, n block cols).  Returns two
    float64 arrays, one value per block, with the conventions of
    :func:`_whole_spectral_errors` applied per block (each block centred on
    its own mean, tolerance from its own AC RMS).  Strips of
    _STRIP_BLOCK_ROWS block rows are centred, transformed
    (:func:`_block_spectra`) and reduced while in cache.
    """
    size = BLOCK_SIZE_PX
    n_rows, n_cols = centred.shape[0] // size, centred.shape[1] // size
    n_bins, half = size * size, size // 2 + 1
    magnitude_out = np.empty((n_rows, n_cols))
    phase_out = np.empty((n_rows, n_cols))
    for first in range(0, n_rows, _STRIP_BLOCK_ROWS):
        last = min(first + _STRIP_BLOCK_ROWS, n_rows)
        count = last - first
        region = (slice(first * size, last * size), slice(0, n_cols * size))
        blocks_shape = (count, size, n_cols, size)
        view_shape = (count, size, n_cols, half)
        mean_difference = mean_differences[first:last]
        means = _block_means(centred[region], count, n_cols)
        # Ĉ's block means from C's less the exact mean differences (only the
        # centring uses them; the DC bin is handled apart).
        means_hat = means - mean_difference
        polar = []
        for index, (image, image_means) in enumerate(((centred, means),
                                                      (centred_hat, means_hat))):
            blocks = np.subtract(image[region].reshape(blocks_shape),
                                 image_means[:, None, :, None],
                                 out=scratch("blocks", blocks_shape))
            real, imag = _block_spectra(blocks, scratch)
            polar.append(cv2.cartToPolar(
                real.reshape(-1, half), imag.reshape(-1, half),
                magnitude=scratch(f"magnitude{index}", (real.size // half, half)),
                angle=scratch(f"angle{index}", (real.size // half, half))))
        magnitude_squared = np.square(polar[0][0], out=scratch("square", polar[0][0].shape))
        rms = np.sqrt(_block_spectrum_sum(magnitude_squared.reshape(view_shape)) / n_bins)
        tolerance = (PHASE_MAGNITUDE_TOLERANCE * rms).astype(np.float32)[:, None, :, None]
        magnitude_error, phase_error = _bin_errors(*polar, tolerance, view_shape, scratch)
        magnitude_sum = _block_spectrum_sum(magnitude_error)
        magnitude_sum += (n_bins * np.square(mean_difference.astype(np.float64))
                          - magnitude_error[:, 0, :, 0])
        phase_sum = _block_spectrum_sum(phase_error) - phase_error[:, 0, :, 0]
        magnitude_out[first:last] = magnitude_sum / n_bins
        phase_out[first:last] = phase_sum / n_bins
    return magnitude_out.ravel(), phase_out.ravel()


@lru_cache(maxsize=2)
def _block_dft_matrices(size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The unitary 2-D rfft of a size x size block as real matrix products.

    Along a block row, A = X @ cos and B = X @ sin (columns v = 0..size/2)
    give the 1-D spectrum A - iB.  Down the block, Re Y = C A - S B and
    Im Y = -S A - C B with C, S the cosines and sines of 2 pi u n / size;
    as C is even and S odd in u, the rows u = 0..size/2 of C and S give all
    of Y.  Returns (cos, sin, stacked) with stacked[0] = [C; S] applied to A
    and stacked[1] = [-C; S] applied to B, float32, each stage scaled by
    1 / sqrt(size).
    """
    n = np.arange(size, dtype=np.float64)
    half = np.arange(size // 2 + 1, dtype=np.float64)
    scale = 1.0 / np.sqrt(size)
    along = 2.0 * np.pi * np.outer(n, half) / size
    down = 2.0 * np.pi * np.outer(half, n) / size
    cos, sin = np.cos(down) * scale, np.sin(down) * scale
    stacked = np.stack([np.vstack([cos, sin]), np.vstack([-cos, sin])])
    return tuple(m.astype(np.float32) for m in (
        np.cos(along) * scale, np.sin(along) * scale, stacked))


def _block_spectra(blocks: np.ndarray, scratch: _Scratch) -> tuple[np.ndarray, np.ndarray]:
    """Real and imaginary parts of the unitary rfft2 of every block of a strip.

    ``blocks`` is (block rows, size, block cols, size) in the image's own
    layout; the results are contiguous float32 (block rows, u, block cols, v),
    v = 0..size/2.  Batched BLAS products (:func:`_block_dft_matrices`): for
    32 x 32 blocks they match a batched FFT, and they give the real and
    imaginary planes apart, as ``cv2.cartToPolar`` needs them.  The second
    stage makes rows u <= size/2 only; row size-u follows from the symmetry
    of C and S: Re Y(size-u) = C A + S B, Im Y(size-u) = S A - C B.
    """
    n_rows, size, n_cols, _ = blocks.shape
    half = size // 2 + 1
    n_mirror = size - half  # rows u = half..size-1, mirrors of u = half-2..1
    cos, sin, stacked = _block_dft_matrices(size)
    along = scratch("along", (n_rows, 2, size, n_cols, half))
    rows = blocks.reshape(n_rows, size * n_cols, size)
    np.matmul(rows, cos, out=along[:, 0].reshape(n_rows, size * n_cols, half))
    np.matmul(rows, sin, out=along[:, 1].reshape(n_rows, size * n_cols, half))
    down = np.matmul(stacked, along.reshape(n_rows, 2, size, n_cols * half),
                     out=scratch("down", (n_rows, 2, 2 * half, n_cols * half)))
    ca, sa = down[:, 0, :half], down[:, 0, half:]
    minus_cb, sb = down[:, 1, :half], down[:, 1, half:]
    shape = (n_rows, size, n_cols, half)
    real, imag = scratch("real", shape), scratch("imag", shape)
    flat_real = real.reshape(n_rows, size, n_cols * half)
    flat_imag = imag.reshape(n_rows, size, n_cols * half)
    mirror = slice(n_mirror, 0, -1)
    np.subtract(ca, sb, out=flat_real[:, :half])
    np.add(ca[:, mirror], sb[:, mirror], out=flat_real[:, half:])
    np.subtract(minus_cb, sa, out=flat_imag[:, :half])
    np.add(sa[:, mirror], minus_cb[:, mirror], out=flat_imag[:, half:])
    return real, imag


def _block_means(strip: np.ndarray, n_rows: int, n_cols: int) -> np.ndarray:
    """(n_rows, n_cols) float32 means of the full blocks of a strip (exact box
    means from OpenCV's area resampling at an integer factor)."""
    return cv2.resize(strip, (n_cols, n_rows), interpolation=cv2.INTER_AREA)


def _block_spectrum_sum(values: np.ndarray) -> np.ndarray:
    """Per-block sum over the full spectrum of a real block from its rfft half.

    ``values`` is (block rows, u, block cols, v), contiguous, with v the
    size // 2 + 1 rfft columns.  Columns other than 0 and the Nyquist one stand
    for themselves and their mirror image, so they count twice: a weighted sum
    over v (one BLAS matrix-vector product), then float64 sums over u.
    """
    weights = _half_spectrum_weights(values.shape[-1], BLOCK_SIZE_PX)
    per_row = values.reshape(-1, values.shape[-1]) @ weights
    return per_row.reshape(values.shape[:-1]).sum(axis=1, dtype=np.float64)


@lru_cache(maxsize=4)
def _half_spectrum_weights(n_half: int, size: int) -> np.ndarray:
    """How often each rfft column counts in the full spectrum of length ``size``."""
    weights = np.full(n_half, 2.0, np.float32)
    weights[0] = 1.0
    if size % 2 == 0:
        weights[-1] = 1.0
    return weights


def _largest(values: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` largest entries of a 2-D array, in no particular order.

    They lie in the rows whose maximum is at least the count-th largest row
    maximum, so only those rows are partitioned, not the whole image.
    """
    row_max = values.max(axis=1)
    count_rows = min(count, row_max.size)
    threshold = np.partition(row_max, row_max.size - count_rows)[row_max.size - count_rows]
    candidates = values[row_max >= threshold].ravel()
    count = min(count, candidates.size)
    return np.partition(candidates, candidates.size - count)[-count:]


def _safe_ratio(numerator: float, denominator: float) -> float:
    """numerator / denominator, 0 when both images are black (nothing to compare)."""
    return numerator / denominator if denominator > 0.0 else 0.0


def compute_image_quality_measures(planes: Sequence[np.ndarray]) -> ImageQualityMeasures:
    """All 13 IQMs between the image given as ``uint8`` planes and its denoised copy.

    Parameters
    ----------
    planes : sequence of 2-D uint8 arrays
        The colour channels (K = 3) or the single grey channel (K = 1) of an
        image at least BLOCK_SIZE_PX on each side (the caller checks).

    Returns
    -------
    ImageQualityMeasures
        Definitions (Avcibas et al. 2002, with the choices made here):

        * mean absolute / square error: (1/K) sum_k (1/N) sum |C-Ĉ|^(1 or 2);
        * modified infinity norm: sqrt of the mean of the r =
          INFINITY_NORM_COUNT largest squared pixel deviations, the deviation
          of a pixel being the RMS over channels of C-Ĉ (so a grey image and
          its three-channel copy agree);
        * normalised cross-correlation: (1/K) sum_k sum C Ĉ / sum C^2
          (1 for a black channel);
        * Czekanowski correlation: (1/N) sum_pixels
          (1 - 2 sum_k min(C,Ĉ) / sum_k (C+Ĉ)), a pixel black in both counting 0;
        * spectral magnitude / phase error: (1/K) sum_k (1/N) sum_bins
          (M-M̂)^2, resp. (φ-φ̂)^2; phase-magnitude error:
          lambda*phase + (1-lambda)*magnitude with lambda = SPECTRAL_PHASE_WEIGHT;
        * block versions: the same per BLOCK_SIZE_PX block (its own DFT),
          averaged over channels, then the median over blocks;
        * HVS normalised absolute / mean square error:
          (1/K) sum_k sum |U{C}-U{Ĉ}|^(1 or 2) / sum |U{C}|^(1 or 2), with
          U{C} = IDCT(H(rho) DCT(C)) and H Nill's band-pass (:func:`hvs_band_pass`).
    """
    n_channels = len(planes)
    rows, cols = planes[0].shape
    n_pixels = rows * cols
    shape = (rows, cols)
    n_block_rows, n_block_cols = rows // BLOCK_SIZE_PX, cols // BLOCK_SIZE_PX
    scratch = _thread_scratch()

    channels, denoised, means = [], [], []
    hvs_absolute = hvs_square = 0.0
    for index, plane in enumerate(planes):
        channel = scratch(f"channel{index}", shape)
        np.copyto(channel, plane)
        channels.append(channel)
        denoised.append(denoise(channel, dst=scratch(f"denoised{index}", shape)))
        means.append(cv2.mean(plane)[0])
        absolute_ratio, square_ratio = _hvs_ratios(channel, scratch)
        hvs_absolute += absolute_ratio
        hvs_square += square_ratio

    # The per-pixel measures run a strip of rows at a time with all channels
    # together, so the per-pixel channel sums never leave the cache and each
    # image is read from memory once for all of them.
    cross_terms = [0.0] * n_channels
    difference_totals = [0.0] * n_channels
    block_mean_differences = [np.empty((n_block_rows, n_block_cols), np.float32)
                              for _ in planes]
    absolute_total = square_total = czekanowski_total = 0.0
    candidates = []
    tiny = float(np.finfo(np.float32).tiny)
    for start in range(0, rows, _STRIP_ROWS):
        part = slice(start, min(start + _STRIP_ROWS, rows))
        strip_shape = (part.stop - start, cols)
        # Per-pixel sums over the channels: sum_k (C-Ĉ)^2, sum_k |C-Ĉ|, sum_k (C+Ĉ).
        deviation_sq_sum = scratch("deviation_sq_sum", strip_shape)
        absdiff_sum = scratch("absdiff_sum", strip_shape)
        total_sum = scratch("total_sum", strip_shape)
        for index in range(n_channels):
            c, c_hat = channels[index][part], denoised[index][part]
            d = cv2.subtract(c, c_hat, dst=scratch("difference", strip_shape))
            # sum C Ĉ = sum C^2 - sum C (C - Ĉ): the small term is summed apart.
            cross_terms[index] += float(np.dot(c.ravel(), d.ravel()))
            difference_totals[index] += cv2.sumElems(d)[0]
            block_stop = min(part.stop, n_block_rows * BLOCK_SIZE_PX)
            if block_stop > start:  # strips start on block boundaries
                first, last = start // BLOCK_SIZE_PX, block_stop // BLOCK_SIZE_PX
                block_mean_differences[index][first:last] = _block_means(
                    d[: block_stop - start, : n_block_cols * BLOCK_SIZE_PX],
                    last - first, n_block_cols)
            if index == 0:
                cv2.multiply(d, d, dst=deviation_sq_sum)
                cv2.absdiff(c, c_hat, dst=absdiff_sum)
                cv2.add(c, c_hat, dst=total_sum)
            else:
                cv2.accumulateSquare(d, deviation_sq_sum)
                cv2.accumulate(cv2.absdiff(c, c_hat, dst=d), absdiff_sum)
                cv2.accumulate(c, total_sum)
                cv2.accumulate(c_hat, total_sum)
            # Centred in place (C and Ĉ have the same mean) for the spectral
            # passes, now that the pixel measures are done with the strip.
            cv2.subtract(c, means[index], dst=c)
            cv2.subtract(c_hat, means[index], dst=c_hat)
        # cv2.sumElems accumulates in float64.
        absolute_total += cv2.sumElems(absdiff_sum)[0]
        square_total += cv2.sumElems(deviation_sq_sum)[0]
        candidates.append(_largest(deviation_sq_sum, INFINITY_NORM_COUNT))
        # sum_k |C-Ĉ| <= sum_k (C+Ĉ), so a pixel black in both images gives 0 / tiny = 0.
        cv2.max(total_sum, tiny, dst=total_sum)
        czekanowski_total += cv2.sumElems(cv2.divide(absdiff_sum, total_sum, dst=absdiff_sum))[0]

    cross_correlation = 0.0
    for plane, cross_term in zip(planes, cross_terms, strict=True):
        energy = float(cv2.norm(plane, cv2.NORM_L2SQR))
        cross_correlation += (energy - cross_term) / energy if energy > 0.0 else 1.0
    spectral_magnitude = spectral_phase = 0.0
    block_magnitude = block_phase = 0.0
    for index in range(n_channels):
        centred, centred_hat = channels[index], denoised[index]
        mean_difference = float(np.float32(difference_totals[index] / n_pixels))
        magnitude, phase = _whole_spectral_errors(centred, centred_hat, mean_difference, scratch)
        spectral_magnitude += magnitude
        spectral_phase += phase
        magnitude_blocks, phase_blocks = _block_spectral_errors(
            centred, centred_hat, block_mean_differences[index], scratch
        )
        block_magnitude = block_magnitude + magnitude_blocks
        block_phase = block_phase + phase_blocks

    absolute_error = absolute_total / n_pixels
    square_error = square_total / n_pixels
    candidates = np.concatenate(candidates)
    count = min(INFINITY_NORM_COUNT, candidates.size)
    largest = np.partition(candidates, candidates.size - count)[-count:] / np.float32(n_channels)
    czekanowski = czekanowski_total / n_pixels
    if scratch.nbytes > _SCRATCH_KEEP_BYTES:
        scratch.clear()
    block_magnitude = block_magnitude / n_channels
    block_phase = block_phase / n_channels
    lam = SPECTRAL_PHASE_WEIGHT
    spectral_magnitude /= n_channels
    spectral_phase /= n_channels
    return ImageQualityMeasures(
        mean_absolute_error_level=absolute_error / n_channels,
        mean_square_error_level2=square_error / n_channels,
        modified_infinity_norm_level=float(np.sqrt(largest.mean(dtype=np.float64))),
        normalised_cross_correlation=cross_correlation / n_channels,
        czekanowski_correlation=czekanowski,
        spectral_magnitude_error_level2=spectral_magnitude,
        spectral_phase_error_rad2=spectral_phase,
        spectral_phase_magnitude_error=lam * spectral_phase + (1 - lam) * spectral_magnitude,
        block_spectral_magnitude_error_level2=float(np.median(block_magnitude)),
        block_spectral_phase_error_rad2=float(np.median(block_phase)),
        block_spectral_phase_magnitude_error=float(
            np.median(lam * block_phase + (1 - lam) * block_magnitude)
        ),
        hvs_normalised_absolute_error=hvs_absolute / n_channels,
        hvs_normalised_mean_square_error=hvs_square / n_channels,
    )
