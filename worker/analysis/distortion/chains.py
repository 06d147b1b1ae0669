"""Sub-pixel edge chains of a photo: detected and chained on a reduced image,
refined at full resolution, texture chains without a straight piece dropped."""

from __future__ import annotations

import math

import cv2
import numpy as np

from lensprint.worker.analysis.distortion.edges import (
    detect_subpixel_edges,
    refine_along_gradient,
)
from lensprint.worker.analysis.distortion.params import DistortionParams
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
        edges = detect_subpixel_edges(
            image, smoothing_sigma_px=settings.smoothing_sigma_px,
            low_threshold=settings.canny_low, high_threshold=settings.canny_high,
        )
        return trace_edge_chains(edges, min_points=max(int(min_piece_px), 3),
                                 step=settings.chain_step_points)
    n_rows, n_cols = image.shape
    small_size = (n_cols // factor, n_rows // factor)
    if image.dtype == np.uint8 and factor <= 16:
        # Area sums of 8-bit values scaled by factor^2 are exact in 16 bits: the
        # same average as from float, without a full-resolution float copy.
        scaled = cv2.multiply(image, factor * factor, dtype=cv2.CV_16U)
        small = (cv2.resize(scaled, small_size, interpolation=cv2.INTER_AREA)
                 .astype(np.float32) * np.float32(1.0 / (factor * factor)))
    else:
        small = cv2.resize(image, small_size, interpolation=cv2.INTER_AREA)
    edges = detect_subpixel_edges(
        small, smoothing_sigma_px=settings.smoothing_sigma_px,
        low_threshold=settings.canny_low, high_threshold=settings.canny_high,
    )
    coarse = trace_edge_chains(edges, min_points=max(int(min_piece_px / factor), 3),
                               step=settings.chain_step_points)
    # Area reduction: small pixel i covers full pixels [i s, (i + 1) s).
    scale = np.array([n_rows / small.shape[0], n_cols / small.shape[1]])
    approximate = (coarse.points_px + 0.5) * scale - 0.5
    coarse, approximate = _chains_with_straight_pieces(coarse, approximate, min_piece_px,
                                                       settings)
    # cv2.GaussianBlur's float kernel (+-4 sigma), applied to 8-bit input directly.
    sigma = settings.smoothing_sigma_px
    kernel = cv2.getGaussianKernel(round(8.0 * sigma + 1.0) | 1, sigma, cv2.CV_32F)
    smooth = cv2.sepFilter2D(image, cv2.CV_32F, kernel, kernel,
                             borderType=cv2.BORDER_REPLICATE)
    # The coarse positions are off by up to half a reduced pixel, more at blurred
    # edges: the profile reaches one full-resolution pixel beyond the reduction.
    refined = refine_along_gradient(smooth, approximate, coarse.gradient / scale,
                                    half_width_px=factor + 1)
    return EdgeChains(refined, coarse.bounds, coarse.gradient / scale)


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
