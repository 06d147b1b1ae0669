"""Sub-pixel edge chains of a photo: detected and chained on a reduced image,
refined at full resolution, texture chains without a straight piece dropped.

With ``ridge_lines``, thin bars (cornices, mullions, cables) also enter as one
centre-line chain each (:mod:`~lensprint.worker.analysis.distortion.ridges`)."""

from __future__ import annotations

import math

import cv2
import numpy as np

from lensprint.worker.analysis.distortion.edges import (
    SubpixelEdges,
    detect_subpixel_edges,
    refine_along_gradient,
)
from lensprint.worker.analysis.distortion.params import DistortionParams
from lensprint.worker.analysis.distortion.ridges import detect_ridges, refine_ridge_centre
from lensprint.worker.analysis.distortion.segments import (
    EdgeChains,
    cut_at_corners,
    ranges_to_index,
    trace_edge_chains,
)


def edge_chains(image: np.ndarray, min_piece_px: float,
                 settings: DistortionParams) -> EdgeChains:
    """Sub-pixel edge chains in full-resolution pixel coordinates.

    With ``detection_downsample`` f > 1 the edges are found and chained on the image
    reduced f times (area average), a quarter of the work for f = 2, and each chain
    point is then moved to the gradient peak of the full-resolution image
    (:func:`refine_along_gradient`), so the fit keeps full-resolution accuracy.
    """
    factor = settings.detection_downsample
    if factor == 1:
        small = image
    else:
        n_rows, n_cols = image.shape
        small_size = (n_cols // factor, n_rows // factor)
        if image.dtype == np.uint8 and factor <= 16:
            # Area sums of 8-bit values scaled by factor^2 are exact in 16 bits:
            # the same average as from float, without a full-resolution float copy.
            scaled = cv2.multiply(image, factor * factor, dtype=cv2.CV_16U)
            small = (cv2.resize(scaled, small_size, interpolation=cv2.INTER_AREA)
                     .astype(np.float32) * np.float32(1.0 / (factor * factor)))
        else:
            small = cv2.resize(image, small_size, interpolation=cv2.INTER_AREA)
    edges = detect_subpixel_edges(
        small, smoothing_sigma_px=settings.smoothing_sigma_px,
        low_threshold=settings.canny_low, high_threshold=settings.canny_high,
    )
    if factor == 1:
        return _concatenate(coarse for coarse, _, _ in _straight_chains(
            small, edges, min_piece_px, settings, np.ones(2)))
    # cv2.GaussianBlur's float kernel (+-4 sigma), applied to 8-bit input directly.
    sigma = settings.smoothing_sigma_px
    kernel = cv2.getGaussianKernel(round(8.0 * sigma + 1.0) | 1, sigma, cv2.CV_32F)
    smooth = cv2.sepFilter2D(image, cv2.CV_32F, kernel, kernel,
                             borderType=cv2.BORDER_REPLICATE)
    # Area reduction: small pixel i covers full pixels [i s, (i + 1) s).
    scale = np.array([n_rows / small.shape[0], n_cols / small.shape[1]])
    # The coarse positions are off by up to half a reduced pixel, more at blurred
    # edges: the profile reaches one full-resolution pixel beyond the reduction.
    return _concatenate(
        EdgeChains(refine(smooth, approximate, coarse.gradient / scale,
                          half_width_px=factor + 1), coarse.bounds, coarse.gradient / scale)
        for coarse, approximate, refine in _straight_chains(small, edges, min_piece_px,
                                                            settings, scale))


def _straight_chains(small: np.ndarray, edges: SubpixelEdges, min_piece_px: float,
                     settings: DistortionParams, scale: np.ndarray) -> list:
    """Chains of the detection image holding a straight piece: (chains at the
    detection scale, their points at full resolution, the refinement that suits
    them) for the edges and, with ``ridge_lines``, for the thin bars.

    Where Canny also finds a bar's two borders, the three lines are parallel and
    within the twin separation: the uncertainty counts them as one cluster
    (:func:`~lensprint.worker.analysis.distortion.grouping.pair_parallel_twins`).
    Taking the borders out of the edges instead (every edge pixel within 2
    detection pixels of a straight bar) was measured worse on ``realdev/sfm``:
    44 instead of 52 of 77 photos measured, 3.89 instead of 3.52 px.
    """
    coarse, approximate = _traced(edges, min_piece_px, settings, scale)
    found = [(coarse, approximate, refine_along_gradient)]
    if settings.ridge_lines:
        ridges = detect_ridges(small, smoothing_sigma_px=settings.smoothing_sigma_px,
                               low_threshold=settings.ridge_low,
                               high_threshold=settings.ridge_high)
        coarse, approximate = _traced(ridges, min_piece_px, settings, scale)
        found.append((coarse, approximate, refine_ridge_centre))
    return found


def _traced(detected, min_piece_px: float, settings: DistortionParams,
            scale: np.ndarray) -> tuple[EdgeChains, np.ndarray]:
    factor = settings.detection_downsample
    coarse = trace_edge_chains(detected, min_points=max(int(min_piece_px / factor), 3),
                               step=settings.chain_step_points)
    if factor == 1:
        return coarse, coarse.points_px
    approximate = (coarse.points_px + 0.5) * scale - 0.5
    return _chains_with_straight_pieces(coarse, approximate, min_piece_px, settings)


def _concatenate(parts) -> EdgeChains:
    """The chains of every part, one after another."""
    parts = list(parts)
    if len(parts) == 1:
        return parts[0]
    offsets = np.cumsum([0] + [len(p.points_px) for p in parts[:-1]])
    bounds = np.r_[[0], *[p.bounds[1:] + o for p, o in zip(parts, offsets, strict=True)]]
    return EdgeChains(np.concatenate([p.points_px for p in parts]), bounds.astype(np.int64),
                      np.concatenate([p.gradient for p in parts]))


def _chains_with_straight_pieces(
    chains: EdgeChains, points_px: np.ndarray, min_piece_px: float,
    settings: DistortionParams,
) -> tuple[EdgeChains, np.ndarray]:
    """Only the chains holding a straight piece of ``min_piece_px`` or more.

    Most chains of a real photo are texture (brick, foliage, gravel): wiggly at
    every scale, without one straight piece.  The lens cannot make them straight
    either: over a piece of 1.5 % of the diagonal its bending is a small fraction of
    the cut tolerance.  So they are dropped before the full-resolution refinement
    and never re-cut in the loop (a third of the points remain on a line-rich
    facade at 4032x3024).  The check runs on the coarse positions with a tolerance
    widened by the coarse localisation error (half a reduced pixel).
    """
    factor = settings.detection_downsample
    tolerance_px = settings.corner_tolerance_px + 0.5 * factor
    starts, _ = cut_at_corners(
        points_px, chains.bounds, tolerance_px=tolerance_px, trim_points=0,
        min_points=max(2, math.ceil(min_piece_px / (factor * settings.chain_step_points))))
    if len(starts) == 0:
        return EdgeChains(np.empty((0, 2)), np.zeros(1, dtype=np.int64),
                          np.empty((0, 2))), np.empty((0, 2))
    chain_of_piece = np.searchsorted(chains.bounds, starts, side="right") - 1
    keep = np.zeros(chains.n_chains, dtype=bool)
    keep[chain_of_piece] = True
    first, last = chains.bounds[:-1][keep], chains.bounds[1:][keep]
    index = ranges_to_index(first, last)
    bounds = np.r_[0, np.cumsum(last - first)].astype(np.int64)
    gradient = None if chains.gradient is None else chains.gradient[index]
    return EdgeChains(chains.points_px[index], bounds, gradient), points_px[index]
