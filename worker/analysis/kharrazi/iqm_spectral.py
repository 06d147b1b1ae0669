"""The spectral measures: DFT magnitude and phase errors, whole-image and per block.

Avcibas, Sankur and Sayood ("Statistical evaluation of image quality
measures", J. Electronic Imaging 11(2), 2002, doi:10.1117/1.1455011) compare
the DFT of a channel and of its denoised copy bin by bin: the mean of
(M - M̂)^2 and of (φ - φ̂)^2 over the unitary DFT of the whole channel
(:func:`_whole_spectral_errors`, from ``cv2.dft``), and the same over each
BLOCK_SIZE_PX block's own DFT (:func:`_block_spectral_errors`, from batched
matrix products, :func:`_block_spectra`).  Both share the per-bin conventions
of :func:`_bin_errors`.  Notation as in
:mod:`lensprint.worker.analysis.kharrazi.iqm_features`, which averages the channels,
takes the median over blocks and forms the phase-magnitude combination.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from lensprint.worker.analysis.kharrazi.iqm_tiling import (
    _BATCH_STRIP_PIXELS,
    _STRIP_PIXELS,
    BLOCK_SIZE_PX,
    _block_means,
    _strip_rows,
)
from lensprint.worker.analysis.kharrazi.scratch_buffers import _Scratch

#: A DFT bin whose magnitude, in C or in Ĉ, is at most this fraction of C's
#: AC RMS has no meaningful phase: float32 rounding puts about 1e-6 of the RMS
#: into every bin, so below 1e-5 the phase would be noise; its phase error
#: counts as zero.  (Exactly zero bins, as in a constant image, are the common
#: case; real bins this small are rare.)
PHASE_MAGNITUDE_TOLERANCE = 1e-5

#: Blocks per strip of the block-spectral pass: about 2 block rows across a
#: 12-megapixel photo; many block rows of narrow planes (the kharrazi-3 tiles
#: stacked end to end), so the batched products stay large.  256 rather than
#: 512 keeps a strip's spectra in the processor's L2 cache: on 24 planes of
#: 256 x 256, one thread, the pass took 20.4 ms against 21.9 ms, with
#: bit-identical values (each block's sums are its own).
_STRIP_BLOCKS = 256


def _unpack_ccs_column(packed: np.ndarray) -> np.ndarray:
    """The complex column of a 2-D DFT that OpenCV stores as a 1-D CCS vector
    (the real-valued columns 0 and, for even widths, the Nyquist one):
    [Re Y0, Re Y1, Im Y1, Re Y2, Im Y2, ..., (Re Y(n/2) if n is even)],
    completed by Hermitian symmetry Y(n-u) = conj Y(u).  Along the last axis of
    ``packed`` (several columns at once)."""
    n = packed.shape[-1]
    column = np.empty(packed.shape, np.complex64)
    column[..., 0] = packed[..., 0]
    n_pairs = (n - 1) // 2
    column[..., 1 : 1 + n_pairs].real = packed[..., 1 : 1 + 2 * n_pairs : 2]
    column[..., 1 : 1 + n_pairs].imag = packed[..., 2 : 2 + 2 * n_pairs : 2]
    if n % 2 == 0:
        column[..., n // 2] = packed[..., n - 1]
    column[..., n - n_pairs :] = np.conj(column[..., 1 : 1 + n_pairs][..., ::-1])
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
    tolerances: np.ndarray,
    segments: list[tuple[int, int, int]],
    scratch: _Scratch,
) -> tuple[np.ndarray, np.ndarray]:
    """The sums of :func:`_bin_errors` over the rows of each segment
    (plane, first row, end row) of a strip, with that plane's tolerance, without
    writing the per-bin arrays out: ``cv2.norm`` forms the squared differences and
    the masked sum of squares itself (float64 sums).  Returns two arrays, one sum
    per plane of ``tolerances``."""
    (magnitude, angle), (magnitude_hat, angle_hat) = polar, polar_hat
    shape = magnitude.shape
    turn = cv2.absdiff(angle, angle_hat, dst=scratch("turn", shape))
    other_way = np.subtract(np.float32(2.0 * np.pi), turn, out=angle)
    phase_error = cv2.min(turn, other_way, dst=turn)
    smaller = cv2.min(magnitude, magnitude_hat, dst=angle_hat)
    magnitude_sums, phase_sums = np.zeros(tolerances.size), np.zeros(tolerances.size)
    for plane, first, last in segments:
        part = slice(first, last)
        magnitude_sums[plane] = cv2.norm(magnitude[part], magnitude_hat[part], cv2.NORM_L2SQR)
        meaningful = cv2.compare(smaller[part], float(tolerances[plane]), cv2.CMP_GT,
                                 dst=scratch("meaningful_mask", (last - first, shape[1]),
                                             np.uint8))
        phase_sums[plane] = cv2.norm(phase_error[part], cv2.NORM_L2SQR, mask=meaningful)
    return magnitude_sums, phase_sums


def _plane_segments(start: int, n: int, rows: int) -> list[tuple[int, int, int]]:
    """(plane, first row, end row) within the strip [start, start + n) of planes of
    ``rows`` rows stacked end to end, one per plane the strip covers."""
    return [(plane, max(start, plane * rows) - start, min(start + n, (plane + 1) * rows) - start)
            for plane in range(start // rows, (start + n - 1) // rows + 1)]


def _whole_spectral_errors(
    centred: np.ndarray, centred_hat: np.ndarray, mean_differences: np.ndarray,
    scratch: _Scratch,
) -> tuple[np.ndarray, np.ndarray]:
    """Per plane, the per-bin means of (M - M̂)^2 and (φ - φ̂)^2 over its unitary DFT.

    ``centred`` is a (P, rows, cols) stack of channels C, each minus its mean,
    ``centred_hat`` the Ĉ, each minus a constant; ``mean_differences`` the P means
    of C - Ĉ.  Returns two float64 arrays of P values.  Centring keeps the large
    DC term from leaking float32 rounding into the other bins; the DC bin's
    magnitude error is then added exactly from the mean difference and its phase
    error is 0 (both means are >= 0).  A bin whose magnitude in either image is
    at most PHASE_MAGNITUDE_TOLERANCE of C's AC RMS (from Parseval) has no
    meaningful phase and adds no phase error.  The phase difference is wrapped
    to [0, pi]; angles come from ``cv2.cartToPolar`` (within 2e-4 rad of
    atan2, measured), far faster than numpy's atan2 and well below the phase
    differences being averaged.

    Both spectra come from ``cv2.dft`` (real input, OpenCV's packed CCS
    layout, the fastest transform at hand): columns 1..cols/2-1 of the half
    spectrum are Re/Im pairs of each row, read in place as complex numbers and
    processed a strip of rows at a time (the rows of all planes end to end, so
    small planes such as the kharrazi-3 tiles are processed many at once);
    columns 0 and cols/2 are 1-D CCS vectors (:func:`_unpack_ccs_column`).
    """
    n_planes, rows, cols = centred.shape
    n_bins = rows * cols
    if n_planes > 1 and n_bins > _STRIP_PIXELS:  # large planes: one at a time (memory)
        parts = [_whole_spectral_errors(centred[p : p + 1], centred_hat[p : p + 1],
                                        mean_differences[p : p + 1], scratch)
                 for p in range(n_planes)]
        return tuple(np.concatenate([part[i] for part in parts]) for i in (0, 1))
    # Unnormalised spectra: sum |Y|^2 = N sum C^2, so the AC RMS of |Y| is
    # sqrt(sum C^2).
    tolerances = np.array([np.float32(PHASE_MAGNITUDE_TOLERANCE
                                      * np.sqrt(cv2.norm(plane, cv2.NORM_L2SQR)))
                           for plane in centred], np.float32)
    spectra = [scratch(f"spectrum{index}", centred.shape) for index in range(2)]
    for index, images in enumerate((centred, centred_hat)):
        for plane in range(n_planes):
            cv2.dft(images[plane], dst=spectra[index][plane])
    n_inner = (cols - 1) // 2
    inner = [s[:, :, 1 : 1 + 2 * n_inner].view(np.complex64).reshape(n_planes * rows, n_inner)
             for s in spectra]
    magnitude_sums, phase_sums = np.zeros(n_planes), np.zeros(n_planes)
    # Strips of rows within a large plane, of whole planes when they are small.
    strip = _strip_rows(rows, cols) if n_bins > _STRIP_PIXELS else \
        max(1, _BATCH_STRIP_PIXELS // (rows * max(n_inner, 1))) * rows
    for start in range(0, n_planes * rows, strip):
        n = min(strip, n_planes * rows - start)
        polar = [_polar(s[start : start + n], str(i), scratch) for i, s in enumerate(inner)]
        magnitude_part, phase_part = _bin_error_sums(
            *polar, tolerances, _plane_segments(start, n, rows), scratch)
        # Each inner column stands for itself and its mirror image.
        magnitude_sums += 2.0 * magnitude_part
        phase_sums += 2.0 * phase_part
    edge_columns = [0] + ([cols - 1] if cols % 2 == 0 else [])
    edges = [_unpack_ccs_column(np.moveaxis(s[:, :, edge_columns], 2, 1))
             .reshape(-1, rows) for s in spectra]  # (planes x edge columns, rows)
    polar = [_polar(e, str(i), scratch) for i, e in enumerate(edges)]
    view_shape = (n_planes, len(edge_columns), rows)
    magnitude_error, phase_error = _bin_errors(*polar, tolerances[:, None, None], view_shape,
                                               scratch)
    magnitude_sums += (magnitude_error.sum(axis=(1, 2), dtype=np.float64)
                       - magnitude_error[:, 0, 0])
    phase_sums += phase_error.sum(axis=(1, 2), dtype=np.float64) - phase_error[:, 0, 0]
    magnitude_sums = magnitude_sums / n_bins + n_bins * np.square(mean_differences)
    return magnitude_sums / n_bins, phase_sums / n_bins


def _block_spectral_errors(
    centred: np.ndarray, centred_hat: np.ndarray, mean_differences: np.ndarray, scratch: _Scratch
) -> tuple[np.ndarray, np.ndarray]:
    """Per-bin means of (M - M̂)^2 and (φ - φ̂)^2 of each block's own unitary DFT.

    The blocks are the full BLOCK_SIZE_PX squares of the channel, partial
    ones at the right and bottom edges left out, in row-major order; the
    inputs are C and Ĉ, in each block less the same constant (several planes
    of whole block rows may be stacked end to end: their blocks are the
    planes' blocks in turn), and the block means of C - Ĉ (n block rows,
    n block cols).  Returns two
    float64 arrays, one value per block, with the conventions of
    :func:`_whole_spectral_errors` applied per block (each block centred on
    its own mean, tolerance from its own AC RMS).  Strips of
    about _STRIP_BLOCKS blocks are centred, transformed
    (:func:`_block_spectra`) and reduced while in cache.
    """
    size = BLOCK_SIZE_PX
    n_rows, n_cols = centred.shape[0] // size, centred.shape[1] // size
    n_bins, half = size * size, size // 2 + 1
    magnitude_out = np.empty((n_rows, n_cols))
    phase_out = np.empty((n_rows, n_cols))
    strip = max(1, _STRIP_BLOCKS // n_cols)
    for first in range(0, n_rows, strip):
        last = min(first + strip, n_rows)
        count = last - first
        region = (slice(first * size, last * size), slice(0, n_cols * size))
        blocks_shape = (count, size, n_cols, size)
        view_shape = (count, size, n_cols, half)
        mean_difference = mean_differences[first:last]
        means = _block_means(centred[region], count, n_cols)
        # Ĉ's block means from C's less the exact mean differences (only the
        # centring uses them; the DC bin is handled apart).
        means_hat = means - mean_difference
        # Each block less its mean, with the means repeated along the block's
        # row (the same float32 subtraction): numpy's broadcast over a
        # 32-sample inner axis cost 1.4x this, measured.
        row_shape = (count, size, n_cols * size)
        polar = []
        for index, (image, image_means) in enumerate(((centred, means),
                                                      (centred_hat, means_hat))):
            blocks = scratch("blocks", blocks_shape)
            np.subtract(image[region].reshape(row_shape),
                        np.repeat(image_means, size, axis=1)[:, None, :],
                        out=blocks.reshape(row_shape))
            real, imag = _block_spectra(blocks, scratch)
            polar.append(cv2.cartToPolar(
                real.reshape(-1, half), imag.reshape(-1, half),
                magnitude=scratch(f"magnitude{index}", (real.size // half, half)),
                angle=scratch(f"angle{index}", (real.size // half, half))))
        magnitude_squared = np.square(polar[0][0], out=scratch("square", polar[0][0].shape))
        rms = np.sqrt(_block_spectrum_sum(magnitude_squared.reshape(view_shape)) / n_bins)
        # Repeated along each block's v columns, so the comparison runs over
        # whole rows of bins instead of 17-bin inner loops (same comparison).
        tolerance = np.repeat((PHASE_MAGNITUDE_TOLERANCE * rms).astype(np.float32), half,
                              axis=1)[:, None, :]
        magnitude_error, phase_error = (errors.reshape(view_shape) for errors in _bin_errors(
            *polar, tolerance, (count, size, n_cols * half), scratch))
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
