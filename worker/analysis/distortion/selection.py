"""Straight segments under the current estimate, and the fit that drops the
segments staying curved (Devernay & Faugeras 2001, section 4.3)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lensprint.worker.analysis.distortion.bends import bent_segments, segment_bows
from lensprint.worker.analysis.distortion.grouping import group_distant_collinear
from lensprint.worker.analysis.distortion.params import DistortionParams
from lensprint.worker.analysis.distortion.radial_fit import RadialFit, RadialProblem
from lensprint.worker.analysis.distortion.segments import (
    EdgeChains,
    Segments,
    cut_at_corners,
    join_collinear,
    segment_lengths,
    select_segments,
)


def same_segments(a: Segments, b: Segments) -> bool:
    return (a.n_segments == b.n_segments and np.array_equal(a.bounds, b.bounds)
            and np.array_equal(a.point_index, b.point_index))


def straight_segments(
    chains: EdgeChains, undistorted_px: np.ndarray, min_length_px: float,
    cut_piece_px: float, settings: DistortionParams,
) -> Segments:
    """The segments of ``chains`` straight in the geometry ``undistorted_px``: cut at
    corners, joined across gaps, grouped along their line, long enough.

    ``settings.detection_downsample`` is the reduction actually applied (traced
    points lie that many pixels apart before thinning).
    """
    spacing_px = settings.detection_downsample * settings.chain_step_points
    starts, stops = cut_at_corners(
        undistorted_px, chains.bounds, tolerance_px=settings.corner_tolerance_px,
        # Counted in traced points: the same trim whatever the thinning.
        trim_points=-(-settings.corner_trim_points // settings.chain_step_points),
        min_points=math.ceil(cut_piece_px / spacing_px),
    )
    diagonal_px = min_length_px / settings.min_length_fraction
    segments = join_collinear(
        undistorted_px, starts, stops,
        max_gap_px=max(settings.join_gap_fraction * diagonal_px, 2.0),
        max_angle_rad=math.radians(settings.join_angle_deg),
        tolerance_px=settings.corner_tolerance_px,
    )
    segments = group_distant_collinear(
        undistorted_px, segments, max_angle_rad=math.radians(settings.join_angle_deg),
        tolerance_px=settings.corner_tolerance_px)
    long_enough = segment_lengths(undistorted_px, segments) >= min_length_px
    return select_segments(segments, long_enough)


@dataclass(frozen=True)
class SampledFit:
    """A fit with the (subsampled) points it used."""

    result: RadialFit
    points: np.ndarray
    segment_id: np.ndarray
    n_segments: int
    robust_scale_px: float
    noise_var: float = 0.0
    geometric: bool = False
    # The reduced point data of the fit, for the covariances to reuse (optional).
    problem: RadialProblem | None = None


def fit_without_outliers(
    normalised: np.ndarray, segments: Segments, k: np.ndarray, half_diagonal_px: float,
    floor_px: float, settings: DistortionParams, noise_var: float = 0.0,
) -> tuple[Segments, SampledFit]:
    """Fit, drop segments that stay curved (circles, foliage, contrast changes), refit.

    The noise scale sigma is the robust (MAD) spread of the point residuals of the
    last fit; the loss scale and the outlier limit follow it, because the edge
    noise varies from image to image by a factor of ten (blur, JPEG, texture).
    The points are reduced once (:class:`RadialProblem`); dropping segments only
    selects rows.
    """
    # Even subsampling keeps each segment's span and its weight by length.
    stride = max(1, math.ceil(len(segments.point_index) / settings.max_points))
    points = normalised[segments.point_index[::stride]]
    segment_id = segments.segment_id()[::stride]
    problem = RadialProblem(points, segment_id, segments.n_segments)
    scale_px = settings.robust_scale_px
    weight = None
    updates = settings.weight_updates
    rounds = 4
    for attempt in range(rounds):
        result = problem.solve(k, pixels_per_unit=half_diagonal_px,
                               robust_scale_px=scale_px, weight=weight,
                               weight_updates=updates, noise_var=noise_var,
                               geometric=settings.geometric_residuals)
        fit = SampledFit(result, points, segment_id, segments.n_segments, scale_px,
                         noise_var, settings.geometric_residuals, problem)
        sigma_px = 1.4826 * float(np.median(np.abs(result.residual_px)))
        scale_px = max(settings.robust_scale_sigmas * sigma_px, 0.01)
        limit = max(settings.outlier_rms_sigmas * sigma_px, floor_px)
        straight = result.segment_rms_px <= limit
        if settings.bow_sigmas > 0:
            # A bow of its own that the joint fit cannot take out: bent in the scene.
            bow_px, bow_se_px = segment_bows(points, segment_id, problem.n_segments,
                                             result.k, half_diagonal_px)
            straight &= ~bent_segments(bow_px, bow_se_px, settings.bow_sigmas)
        k = result.k
        # No selection after the last fit: the segments returned are the fitted ones.
        if (straight.all() or straight.sum() < settings.min_lines
                or attempt == rounds - 1):
            break
        segments = select_segments(segments, straight)
        rows = straight[segment_id]
        points = points[rows]
        segment_id = (np.cumsum(straight) - 1)[segment_id[rows]]
        problem = problem.select(straight)
        # Warm start: the kept points' weights and k are nearly converged already.
        weight = result.weight[rows]
        updates = 1
    return segments, fit
