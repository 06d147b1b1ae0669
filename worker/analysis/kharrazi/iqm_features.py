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
docstrings; the constants fix them.

This module holds the public API (the constants of every pass are
re-exported here), the per-pixel measures and the orchestration of the
passes, which live in their own modules: the denoiser
(:mod:`~lensprint.worker.analysis.kharrazi.iqm_denoise`), the spectral measures
(:mod:`~lensprint.worker.analysis.kharrazi.iqm_spectral`), the HVS measures
(:mod:`~lensprint.worker.analysis.kharrazi.iqm_hvs`), the block and strip layout
(:mod:`~lensprint.worker.analysis.kharrazi.iqm_tiling`) and the per-thread work
arrays (:mod:`~lensprint.worker.analysis.kharrazi.scratch_buffers`).

Notation: C is a channel as float32 8-bit levels, Ĉ its denoised copy, N the
number of pixels, Γ the unitary 2-D DFT (``norm="ortho"``), M = |Γ| and φ its
phase.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from lensprint.worker.analysis.kharrazi.iqm_denoise import (
    DENOISE_BORDER,
    DENOISE_KERNEL_PX,
    DENOISE_SIGMA_PX,
    denoise,
)
from lensprint.worker.analysis.kharrazi.iqm_hvs import HVS_BAND_LIMIT, _hvs_ratios, hvs_band_pass
from lensprint.worker.analysis.kharrazi.iqm_spectral import (
    PHASE_MAGNITUDE_TOLERANCE,
    _block_spectral_errors,
    _whole_spectral_errors,
)
from lensprint.worker.analysis.kharrazi.iqm_tiling import BLOCK_SIZE_PX, _block_means, _strip_rows
from lensprint.worker.analysis.kharrazi.scratch_buffers import _SCRATCH_KEEP_BYTES, _thread_scratch

__all__ = [
    "BLOCK_SIZE_PX",
    "DENOISE_BORDER",
    "DENOISE_KERNEL_PX",
    "DENOISE_SIGMA_PX",
    "HVS_BAND_LIMIT",
    "INFINITY_NORM_COUNT",
    "PHASE_MAGNITUDE_TOLERANCE",
    "SPECTRAL_PHASE_WEIGHT",
    "ImageQualityMeasures",
    "compute_image_quality_measures",
    "denoise",
    "hvs_band_pass",
]

#: r of the modified infinity norm: the r largest pixel deviations are averaged.
INFINITY_NORM_COUNT = 10

#: lambda of the spectral phase-magnitude error, lambda*phase + (1-lambda)*magnitude.
#: Avcibas et al. pick lambda to weigh the two terms commensurately; their value
#: belongs to their unnormalised DFT of 512x512 images and does not transfer to
#: the unitary DFT used here, so the terms are weighted equally.  On photographs
#: the magnitude term (levels^2) is then 10-100 times the phase term (rad^2).
SPECTRAL_PHASE_WEIGHT = 0.5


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
    return compute_tile_image_quality_measures([planes])[0]


@dataclass
class _PixelSums:
    """One tile's sums from the per-pixel pass (:func:`_pixel_pass`)."""

    absolute_total: float
    square_total: float
    czekanowski_total: float
    largest: np.ndarray
    cross_terms: list[float]
    difference_totals: list[float]


def compute_tile_image_quality_measures(
    tiles: Sequence[Sequence[np.ndarray]],
) -> list[ImageQualityMeasures]:
    """The 13 IQMs of each of several equally sized images (the kharrazi-3 tiles).

    Each tile's measures are those of :func:`compute_image_quality_measures`
    with the tile taken as the image (its own denoised copy, DFT, blocks and
    HVS band); only the work is shared: the HVS transforms and the block
    spectra of all tiles and channels run as batched products over the
    stacked planes, where one 256-px tile alone would leave the products too
    small to keep the processor busy.

    Parameters
    ----------
    tiles : sequence of sequences of 2-D uint8 arrays
        Per tile its K channel planes, all of one shape, at least
        BLOCK_SIZE_PX on each side (the caller checks).

    Returns
    -------
    list of ImageQualityMeasures
        One per tile, in order.
    """
    n_tiles, n_channels = len(tiles), len(tiles[0])
    rows, cols = tiles[0][0].shape
    n_pixels = rows * cols
    n_block_rows, n_block_cols = rows // BLOCK_SIZE_PX, cols // BLOCK_SIZE_PX
    scratch = _thread_scratch()
    channels = scratch("channels", (n_tiles, n_channels, rows, cols))
    denoised = scratch("denoised", (n_tiles, n_channels, rows, cols))
    for tile, planes in enumerate(tiles):
        for index, plane in enumerate(planes):
            np.copyto(channels[tile, index], plane)
            denoise(channels[tile, index], dst=denoised[tile, index])
    planes_shape = (n_tiles * n_channels, rows, cols)
    hvs_absolute, hvs_square = _hvs_ratios(channels.reshape(planes_shape), scratch)
    block_mean_differences = np.empty((n_tiles, n_channels, n_block_rows, n_block_cols),
                                      np.float32)
    sums = [_pixel_pass(planes, channels[tile], denoised[tile], block_mean_differences[tile],
                        scratch) for tile, planes in enumerate(tiles)]

    # The spectral passes read the copies the pixel pass centred in place.
    spectral_magnitude, spectral_phase = (values.reshape(n_tiles, n_channels).mean(axis=1)
                                          for values in _whole_spectral_errors(
        channels.reshape(planes_shape), denoised.reshape(planes_shape),
        np.array([float(np.float32(total / n_pixels)) for pixel in sums
                  for total in pixel.difference_totals]), scratch))
    if rows % BLOCK_SIZE_PX == 0:  # the planes end to end are whole block rows
        stacked = [_block_spectral_errors(
            channels.reshape(-1, cols), denoised.reshape(-1, cols),
            block_mean_differences.reshape(-1, n_block_cols), scratch)]
    else:
        stacked = [_block_spectral_errors(channels[t, k], denoised[t, k],
                                          block_mean_differences[t, k], scratch)
                   for t in range(n_tiles) for k in range(n_channels)]
    block_magnitude, block_phase = (
        np.concatenate([values[i] for values in stacked]).reshape(n_tiles, n_channels, -1)
        .mean(axis=1) for i in (0, 1))
    if scratch.nbytes > _SCRATCH_KEEP_BYTES:
        scratch.clear()
    hvs_absolute = hvs_absolute.reshape(n_tiles, n_channels).mean(axis=1)
    hvs_square = hvs_square.reshape(n_tiles, n_channels).mean(axis=1)
    lam = SPECTRAL_PHASE_WEIGHT
    # The medians over each tile's blocks, all tiles in one call per measure.
    block_medians = zip(*(np.median(values, axis=1) for values in (
        block_magnitude, block_phase, lam * block_phase + (1 - lam) * block_magnitude)),
        strict=True)
    measures = []
    for tile, (pixel, medians) in enumerate(zip(sums, block_medians, strict=True)):
        cross_correlation = 0.0
        for plane, cross_term in zip(tiles[tile], pixel.cross_terms, strict=True):
            energy = float(cv2.norm(plane, cv2.NORM_L2SQR))
            cross_correlation += (energy - cross_term) / energy if energy > 0.0 else 1.0
        measures.append(ImageQualityMeasures(
            mean_absolute_error_level=pixel.absolute_total / n_pixels / n_channels,
            mean_square_error_level2=pixel.square_total / n_pixels / n_channels,
            modified_infinity_norm_level=float(np.sqrt(
                (pixel.largest / np.float32(n_channels)).mean(dtype=np.float64))),
            normalised_cross_correlation=cross_correlation / n_channels,
            czekanowski_correlation=pixel.czekanowski_total / n_pixels,
            spectral_magnitude_error_level2=float(spectral_magnitude[tile]),
            spectral_phase_error_rad2=float(spectral_phase[tile]),
            spectral_phase_magnitude_error=float(
                lam * spectral_phase[tile] + (1 - lam) * spectral_magnitude[tile]),
            block_spectral_magnitude_error_level2=float(medians[0]),
            block_spectral_phase_error_rad2=float(medians[1]),
            block_spectral_phase_magnitude_error=float(medians[2]),
            hvs_normalised_absolute_error=float(hvs_absolute[tile]),
            hvs_normalised_mean_square_error=float(hvs_square[tile]),
        ))
    return measures


def _pixel_pass(planes: Sequence[np.ndarray], channels: np.ndarray, denoised: np.ndarray,
                block_mean_differences: np.ndarray, scratch) -> _PixelSums:
    """The per-pixel measures' sums of one tile, and its block means of C - Ĉ.

    ``channels`` and ``denoised`` are the tile's (K, rows, cols) float32 C and
    Ĉ; the pass leaves them centred on each channel's mean for the spectral
    passes.  It runs a strip of rows at a time with all channels together, so
    the per-pixel channel sums never leave the cache and each image is read
    from memory once for all of them.
    """
    n_channels, rows, cols = channels.shape
    n_block_rows, n_block_cols = block_mean_differences.shape[1:]
    means = [cv2.mean(plane)[0] for plane in planes]
    cross_terms = [0.0] * n_channels
    difference_totals = [0.0] * n_channels
    absolute_total = square_total = czekanowski_total = 0.0
    candidates = []
    tiny = float(np.finfo(np.float32).tiny)
    strip = _strip_rows(rows, cols)
    for start in range(0, rows, strip):
        part = slice(start, min(start + strip, rows))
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
                block_mean_differences[index, first:last] = _block_means(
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

    largest = np.concatenate(candidates)
    count = min(INFINITY_NORM_COUNT, largest.size)
    return _PixelSums(absolute_total, square_total, czekanowski_total,
                      np.partition(largest, largest.size - count)[-count:],
                      cross_terms, difference_totals)
