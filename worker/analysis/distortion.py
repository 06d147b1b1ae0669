"""Lens radial distortion k1, k2 of one photo, from its straight lines.

Method: F. Devernay, O. Faugeras, "Straight lines have to be straight", Machine
Vision and Applications 13:14-24, 2001, doi:10.1007/PL00013269, as used for source
camera identification by K. S. Choi, E. Y. Lam, K. K. Y. Wong, Optics Express
14(24):11551, 2006, doi:10.1364/OE.14.011551.

1. Sub-pixel edge points (:mod:`lensprint.worker.analysis.subpixel_edges`).
2. Chains of edge points, cut at corners, joined across small gaps
   (:mod:`lensprint.worker.analysis.line_segments`), pieces of one straight line
   grouped at any distance along it under the current estimate
   (:mod:`lensprint.worker.analysis.line_grouping`), short lines dropped.
3. k1, k2 minimising the squared distances of undistorted points to their segment's
   line (:mod:`lensprint.worker.analysis.radial_fit`), iterated as Devernay does:
   the chains are re-cut and re-selected in the undistorted geometry of the last
   estimate, segments that stay curved are dropped, until the error settles.

Convention (SPEC section 1): r_u = r_d + k1 r_d^3 + k2 r_d^5, centre at the image
centre ((W-1)/2, (H-1)/2), radii in half-diagonals; barrel gives k1 + k2 > 0.

When the lines cannot determine k (too few, or all near the centre where r^3 and
r^5 are tiny) the result is a falsy :class:`FailedEstimate`, never a made-up 0.0.

``DISTORTION_VERSION`` is stored with every measurement.  Bump its number whenever
a change can alter any returned value (defaults, thresholds, edge detector, fit):
stored evidence then records which algorithm produced it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np

from lensprint.worker.analysis.errors import AnalysisError
from lensprint.worker.analysis.line_grouping import (
    group_distant_collinear,
    pair_parallel_twins,
)
from lensprint.worker.analysis.line_segments import (
    EdgeChains,
    Segments,
    cut_at_corners,
    join_collinear,
    ranges_to_index,
    segment_lengths,
    select_segments,
    trace_edge_chains,
)
from lensprint.worker.analysis.radial_fit import RadialFit, RadialProblem, undistort
from lensprint.worker.analysis.subpixel_edges import (
    detect_subpixel_edges,
    refine_along_gradient,
)
from lensprint.worker.analysis.versions import DISTORTION_VERSION

# Smallest image side the estimator accepts: below it no line is long enough.
_MIN_SIDE_PX = 64


@dataclass(frozen=True)
class DistortionParams:
    """Tunable settings of :func:`estimate_distortion` (defaults chosen by
    ``bench/distortion.py`` and ``bench/distortion_params.py``).

    Measured choice (simulated 1600x1200 A80 / EX-Z4 / Caplio GX photos; sweep on
    seed 77, 10 line-rich + 6 line-poor per camera, results in
    ``bench/results/distortion_params.json``):

    * ``min_length_fraction``: 0.05 / 0.075 / 0.1 / 0.125 / 0.15 of the diagonal gave
      median 0.42 / 0.38 / 0.47 / 0.51 / 0.47 px, p90 1.57 / 1.44 / 1.56 / 1.38 /
      1.15 px, ok 97 / 97 / 97 / 93 / 90 %, time 8.7 / 8.3 / 6.9 / 5.8 / 5.3x decode
      (loaded machine).  Devernay's and Choi's "longer than half the image height"
      (0.3 of the diagonal) leaves too few lines: at 0.25 only 30 % were ok.  0.1
      halves the chains of 0.05 at the same accuracy; 0.15 is faster but ok falls
      to the 90 % target.
    * ``canny_low, canny_high`` 30, 75 (instead of 20, 50): median 0.39 vs 0.47 px,
      same ok, 6.1 vs 6.9x: fewer texture edges to chain.
    * ``join_gap_fraction`` (T1) 0.02 (instead of 0.01): p90 1.04 vs 1.56 px, every
      line-rich truth within 3 sigma (was 97 %).
    * Together, on the headline set (seed 2024, 20 + 10 per camera): median
      0.44 px, p90 1.26 px, ok 100 %, truth within 3 sigma 100 %, line-poor honest
      100 %.
    * ``chain_step_points`` 2 (instead of 1; trim and piece lengths kept in traced
      points), headline set: median 0.45 vs 0.45 px, p90 1.35 vs 1.21 px, ok 100 %,
      within 3 sigma 100 %, honest 100 %; estimator CPU time 28.5 vs 43.7 ms, best
      of 3 (decode 6.9 ms; load average 9 on 2 cores).
    * ``max_points`` 2500 (instead of 6000; line-rich photos have 3000-4000 points
      after thinning), headline set: median 0.42 vs 0.45 px, p90 1.35 vs 1.35 px,
      ok 100 %, within 3 sigma 100 % (median error/sigma 0.68 vs 0.73), honest
      100 %; line-rich CPU time 3.68 vs 3.93 x decode.  The error bars stay honest
      because the covariance treats segments, not points, as the independent units.

    distortion-2 additions, chosen on real photos (``bench/distortion_sfm.py`` over the
    77 registered photos of ``realdev/sfm``; figures: measured of 77, median error
    within the covered radius), reported beside the simulated figures:

    * grouping of distant collinear pieces with ``min_piece_fraction`` 0.025:
      32, 5.0 px (distortion-1: 28, 6.2 px); 0.01: 43, 3.9 px but 2x slower.
    * ``corner_tolerance_fraction`` (1 px fixed before): 0.0007 gave 47, 4.1 px;
      0.001 gave 53, 4.3 px, the large photos (D60, E4200, Redmi) gaining most;
      a fixed 2 / 3 px gave 50 / 52 but hurt the 640x480 Samsung set.
    * ``jackknife_covariance``: truth within 3 stated sigma 60 -> 80 %, median
      error/sigma 2.6 -> 1.9; 45 measured (the honest gate drops 8), 3.8 px.
      Simulated (seed 2024, 20 line-rich per camera): median 0.31 px, p90 0.97 px,
      ok 100 %, truth within 3 sigma 100 %.
    * ``min_piece_fraction`` then 0.025 / 0.015 / 0.01 (with twins counted once):
      44 / 50 / 47 measured, 4.0 / 3.6 / 3.6 px covered, corner 7.0 / 5.2 / 5.0 px,
      within 3 sigma 77 / 80 / 83 %; 0.015 adopted (about 20 % slower than 0.025
      at 4032x3024).  Simulated with it (seed 2024): first scenes 0.21 / 0.89 px
      (median / p90) ok 100 %; with the street scenes 0.28 / 0.89 px ok 99 %.

    Attributes
    ----------
    detection_downsample : int
        Edges are detected and chained on the image reduced this many times, then
        refined at full resolution (1: detect at full resolution).
    chain_step_points : int
        Every this-many-th point of each traced chain is kept (1: all).  Neighbouring
        edge points carry nearly the same information (their errors are correlated
        over the smoothing width); fewer points make every later stage cheaper.
    smoothing_sigma_px : float
        Gaussian smoothing before the gradient (at the detection scale, and of the
        full-resolution image used for the refinement).
    canny_low, canny_high : float
        Canny hysteresis thresholds on the Sobel gradient magnitude.
    min_length_fraction : float
        Shortest segment kept, as a fraction of the image diagonal: the extent of
        its line, gaps included, when pieces are grouped.
    min_piece_fraction : float
        Shortest edge chain and piece considered, as a fraction of the diagonal:
        shorter pieces may still join others into a segment (a cornice broken by
        windows), but alone they carry no curvature.
    corner_tolerance_px : float
        Polygonal-approximation tolerance: a chain is cut where it leaves the chord
        by more than this (in the undistorted geometry of the current estimate);
        also the tolerance of joins.  At least this many pixels ...
    corner_tolerance_fraction : float
        ... and at least this fraction of the image diagonal: the edge noise of a
        large photo (phone sharpening, JPEG at 8-12 MP) and the bending left by a
        first estimate grow with its size, and a fixed 1 px cuts its long lines
        into pieces too short to keep.
    corner_trim_points : int
        Edge points (as traced, before ``chain_step_points`` thins them) dropped at
        each end of a piece (corners round edges off).
    join_gap_fraction : float
        Devernay's T1: largest gap between pieces joined into one line, as a
        fraction of the image diagonal.
    join_angle_deg : float
        Largest direction difference of pieces joined into one line.
    robust_scale_px : float
        Soft-L1 loss scale of the first fit; later fits use ``robust_scale_sigmas``
        times the robust spread sigma of the residuals.
    robust_scale_sigmas : float
    outlier_rms_sigmas : float
        Segments whose RMS distance to their line exceeds this many sigma (and
        ``outlier_rms_floor_px``) after a fit are dropped as not straight.
    outlier_rms_floor_px : float
    first_outlier_floor_px : float
        The floor in the first round, fitted from k = 0.
    max_iterations : int
        Re-cut/refit rounds at most.
    relative_tolerance : float
        Stop when the RMS error changes by less than this fraction between rounds.
    max_points : int
        Points used by the fit at most (segments are subsampled evenly).
    weight_updates : int
        Robust (soft-L1) reweightings per fit; Gauss-Newton then converges with
        the weights fixed.
    min_lines : int
        Fewer kept segments than this: ``insufficient_lines``.
    min_radius : float
        Largest radius (half-diagonals) reached by kept lines below this:
        ``insufficient_lines`` (k2 and even the sign of k1 are undetermined).
    max_uncertainty_px : float
        One-sigma uncertainty of the displacement at the worst radius the lines
        cover (r up to ``max_radius``) above this: ``insufficient_lines``.  Beyond
        the covered radius the curve is an extrapolation, reported as such
        (``corner_displacement_std_px``, ``corner_extrapolated``), not gated.
    jackknife_covariance : bool
        Take the leave-one-cluster-out covariance of k when it is larger than the
        cluster-robust one (see ``_statistical_covariance``).
    twin_separation_fraction : float
        Parallel overlapping segments closer than this fraction of the diagonal
        (and at least twice the cut tolerance) are twins, the borders of one thin
        line, and count as one cluster in the uncertainty.
    covered_fraction_corner : float
        Lines reaching this radius (half-diagonals) or beyond make the corner value
        a measurement rather than an extrapolation.
    centre_uncertainty_fraction : float
        Standard deviation of the optical centre's offset from the image centre,
        as a fraction of the larger image side, propagated into k1_std, k2_std
        (0 disables it).
    """

    detection_downsample: int = 2
    chain_step_points: int = 2
    smoothing_sigma_px: float = 1.0
    canny_low: float = 30.0
    canny_high: float = 75.0
    min_length_fraction: float = 0.1
    min_piece_fraction: float = 0.015
    corner_tolerance_px: float = 1.0
    corner_tolerance_fraction: float = 0.001
    corner_trim_points: int = 2
    join_gap_fraction: float = 0.02
    join_angle_deg: float = 2.0
    robust_scale_px: float = 0.5
    robust_scale_sigmas: float = 2.0
    outlier_rms_sigmas: float = 2.5
    outlier_rms_floor_px: float = 0.05
    first_outlier_floor_px: float = 0.3
    max_iterations: int = 8
    relative_tolerance: float = 1e-3
    max_points: int = 2_500
    weight_updates: int = 3
    min_lines: int = 6
    min_radius: float = 0.6
    max_uncertainty_px: float = 5.0
    centre_uncertainty_fraction: float = 0.005
    covered_fraction_corner: float = 0.95
    jackknife_covariance: bool = True
    twin_separation_fraction: float = 0.002

    def validate(self) -> None:
        """Raise :class:`AnalysisError` naming the first out-of-range parameter."""
        positive = (
            "smoothing_sigma_px", "canny_low", "canny_high", "min_length_fraction",
        "min_piece_fraction",
            "corner_tolerance_px", "join_gap_fraction", "robust_scale_px",
            "robust_scale_sigmas", "outlier_rms_sigmas", "outlier_rms_floor_px",
            "first_outlier_floor_px",
            "relative_tolerance", "max_uncertainty_px",
        )
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise AnalysisError(f"{name} must be a positive number, got {value!r}",
                                    code="bad_parameter")
        for name in ("max_iterations", "max_points", "min_lines", "detection_downsample",
                     "weight_updates", "chain_step_points"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise AnalysisError(f"{name} must be an integer >= 1, got {value!r}",
                                    code="bad_parameter")
        if not (isinstance(self.corner_trim_points, int) and self.corner_trim_points >= 0):
            raise AnalysisError("corner_trim_points must be an integer >= 0",
                                code="bad_parameter")
        if self.canny_low > self.canny_high:
            raise AnalysisError("canny_low must be <= canny_high", code="bad_parameter")
        if not 0 < self.min_length_fraction < 1:
            raise AnalysisError("min_length_fraction must be in (0, 1)", code="bad_parameter")
        if not 0 <= self.twin_separation_fraction < 0.05:
            raise AnalysisError("twin_separation_fraction must be in [0, 0.05)",
                                code="bad_parameter")
        if not 0 <= self.corner_tolerance_fraction < 0.01:
            raise AnalysisError("corner_tolerance_fraction must be in [0, 0.01)",
                                code="bad_parameter")
        if not 0 <= self.centre_uncertainty_fraction < 0.5:
            raise AnalysisError("centre_uncertainty_fraction must be in [0, 0.5)",
                                code="bad_parameter")
        if not 0 < self.covered_fraction_corner <= 1:
            raise AnalysisError("covered_fraction_corner must be in (0, 1]",
                                code="bad_parameter")
        if not 0 < self.min_radius <= 1:
            raise AnalysisError("min_radius must be in (0, 1]", code="bad_parameter")
        if not 0 < self.join_angle_deg < 90:
            raise AnalysisError("join_angle_deg must be in (0, 90)", code="bad_parameter")


@dataclass(frozen=True)
class LineSupport:
    """What the kept lines cover: the evidence behind (or missing from) an estimate.

    Attributes
    ----------
    n_lines : int
        Straight segments used.
    total_line_length_px : float
        Sum of their lengths.
    max_radius : float
        Largest radius reached by their points, half-diagonals.
    """

    n_lines: int
    total_line_length_px: float
    max_radius: float


@dataclass(frozen=True)
class DistortionEstimate:
    """A measured radial distortion (truthy).

    Attributes
    ----------
    k1, k2 : float
        SPEC section 1 coefficients.
    k1_std, k2_std : float
        One-sigma uncertainties (cluster-robust, segments as clusters).
    k1_k2_correlation : float
        Correlation of the k1 and k2 errors (they are strongly anti-correlated).
    support : LineSupport
    residual_px : float
        RMS distance of the undistorted edge points to their lines.
    worst_radius_std_px : float
        One-sigma uncertainty of the displacement k1 r^3 + k2 r^5 at the radius in
        [0, 1] where it is largest, in pixels (from the full k1/k2 covariance).
    n_iterations : int
        Re-cut/refit rounds run.
    covered_radius_std_px : float
        The same, over the radii the lines cover (0 <= r <= ``max_radius``): the
        uncertainty of what was measured.
    corner_displacement_px : float
        (k1 + k2) x half-diagonal: the displacement at the corner, pixels.
    corner_displacement_std_px : float
        Its one-sigma uncertainty (covariance propagated).
    corner_extrapolated : bool
        True when no line reaches ``covered_fraction_corner`` of the half-diagonal:
        the corner value then rests on the r^3/r^5 model, not on lines there.
    version : str
    """

    k1: float
    k2: float
    k1_std: float
    k2_std: float
    k1_k2_correlation: float
    support: LineSupport
    residual_px: float
    worst_radius_std_px: float
    n_iterations: int
    covered_radius_std_px: float = math.nan
    corner_displacement_px: float = math.nan
    corner_displacement_std_px: float = math.nan
    corner_extrapolated: bool = True
    version: str = DISTORTION_VERSION
    status: Literal["ok"] = field(default="ok", init=False)

    def __bool__(self) -> bool:
        return True

    def to_json(self) -> dict:
        """SPEC section 2 ``distortion`` object."""
        return {
            "status": self.status,
            "k1": self.k1,
            "k2": self.k2,
            "k1_std": self.k1_std,
            "k2_std": self.k2_std,
            "n_lines": self.support.n_lines,
            "residual_px": self.residual_px,
            "total_line_length_px": self.support.total_line_length_px,
            "max_radius": self.support.max_radius,
            "k1_k2_correlation": self.k1_k2_correlation,
            "worst_radius_std_px": self.worst_radius_std_px,
            "covered_radius_std_px": self.covered_radius_std_px,
            "corner_displacement_px": self.corner_displacement_px,
            "corner_displacement_std_px": self.corner_displacement_std_px,
            "corner_extrapolated": self.corner_extrapolated,
            "reason": None,
            "version": self.version,
        }


@dataclass(frozen=True)
class FailedEstimate:
    """No distortion could be measured (falsy); k1 and k2 are None, never 0.0.

    Attributes
    ----------
    status : {"insufficient_lines", "failed"}
        ``insufficient_lines``: the image lacks the lines that determine k;
        ``failed``: the estimator itself could not complete.
    reason : str
    support : LineSupport
        The lines that were found, for the record.
    version : str
    """

    status: Literal["insufficient_lines", "failed"]
    reason: str
    support: LineSupport
    version: str = DISTORTION_VERSION

    k1 = None
    k2 = None
    k1_std = None
    k2_std = None
    residual_px = None

    def __bool__(self) -> bool:
        return False

    def to_json(self) -> dict:
        """SPEC section 2 ``distortion`` object, with null coefficients."""
        return {
            "status": self.status,
            "k1": None,
            "k2": None,
            "k1_std": None,
            "k2_std": None,
            "n_lines": self.support.n_lines,
            "residual_px": None,
            "total_line_length_px": self.support.total_line_length_px,
            "max_radius": self.support.max_radius,
            "k1_k2_correlation": None,
            "worst_radius_std_px": None,
            "covered_radius_std_px": None,
            "corner_displacement_px": None,
            "corner_displacement_std_px": None,
            "corner_extrapolated": None,
            "reason": self.reason,
            "version": self.version,
        }


_NO_SUPPORT = LineSupport(n_lines=0, total_line_length_px=0.0, max_radius=0.0)


def estimate_distortion(gray: np.ndarray, **params) -> DistortionEstimate | FailedEstimate:
    """Estimate k1, k2 from the straight lines of one luminance image.

    Parameters
    ----------
    gray : ndarray, shape (n_rows, n_cols)
        Luminance: uint8 (0-255), uint16 (0-65535) or float in [0, 1].
    **params
        Overrides of :class:`DistortionParams` fields.

    Returns
    -------
    DistortionEstimate or FailedEstimate
        A falsy ``FailedEstimate`` (status ``insufficient_lines``) when the lines
        do not determine k; status ``failed`` if the fit itself broke down.

    Raises
    ------
    AnalysisError
        For invalid input (wrong shape, dtype, non-finite values, unknown or
        out-of-range parameter).

    Examples
    --------
    >>> import numpy as np
    >>> estimate_distortion(np.zeros((300, 400), np.uint8)).status
    'insufficient_lines'
    """
    settings = _parse_params(params)
    image = _as_luminance_255(gray)
    n_rows, n_cols = image.shape
    half_diagonal_px = math.hypot(n_cols, n_rows) / 2.0
    centre = np.array([(n_rows - 1) / 2.0, (n_cols - 1) / 2.0])
    min_length_px = settings.min_length_fraction * 2.0 * half_diagonal_px
    # The loop below reads one tolerance in pixels: this image's.
    settings = dataclasses.replace(settings, corner_tolerance_px=max(
        settings.corner_tolerance_px,
        settings.corner_tolerance_fraction * 2.0 * half_diagonal_px))
    min_piece_px = min(settings.min_piece_fraction, settings.min_length_fraction) * (
        2.0 * half_diagonal_px)

    chains = _edge_chains(image, min_piece_px, settings)
    if chains.n_chains == 0:
        return FailedEstimate("insufficient_lines", "no edge chain as long as the "
                              f"minimum piece length ({min_piece_px:.0f} px)", _NO_SUPPORT)
    # Fit in centred coordinates divided by the half-diagonal (SPEC section 1).
    normalised = (chains.points_px - centre) / half_diagonal_px
    centre_std_px = settings.centre_uncertainty_fraction * max(n_rows, n_cols)
    return _iterate(chains, normalised, half_diagonal_px, min_length_px, min_piece_px,
                    centre_std_px, settings)


def _edge_chains(image: np.ndarray, min_piece_px: float,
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
    refined = refine_along_gradient(smooth, approximate, coarse.gradient / scale)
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
    starts, stops = cut_at_corners(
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


def _iterate(
    chains: EdgeChains,
    normalised: np.ndarray,
    half_diagonal_px: float,
    min_length_px: float,
    min_piece_px: float,
    centre_std_px: float,
    settings: DistortionParams,
) -> DistortionEstimate | FailedEstimate:
    """Devernay's loop: cut and select in the undistorted geometry, fit, repeat."""
    k = np.zeros(2)
    previous_rms = math.inf
    fit: _Fit | None = None
    segments: Segments | None = None
    previous_candidates: Segments | None = None
    iteration = 0
    for iteration in range(1, settings.max_iterations + 1):
        undistorted_px = undistort(normalised, k) * half_diagonal_px
        candidates = _straight_segments(chains, undistorted_px, min_length_px, min_piece_px,
                                        settings)
        # The same segments as last round (same outlier floor): the fit would find
        # the same k again (to well under 0.01 px), so the loop has converged.
        if (iteration > 2 and previous_candidates is not None
                and _same_segments(candidates, previous_candidates)):
            break
        previous_candidates = segments = candidates
        if segments.n_segments < settings.min_lines:
            break
        # First round: k = 0 leaves every line bent by the true distortion, so only
        # grossly curved segments may go; later rounds judge against the estimate.
        floor_px = settings.first_outlier_floor_px if iteration == 1 else (
            settings.outlier_rms_floor_px)
        segments, fit = _fit_without_outliers(normalised, segments, k, half_diagonal_px,
                                              floor_px, settings)
        moved_px = worst_radius_displacement(*(fit.result.k - k))[0] * half_diagonal_px
        k = fit.result.k
        rms = float(np.sqrt(np.mean(fit.result.residual_px**2)))
        # A re-cut in a geometry that moved no point by a quarter of the cut tolerance
        # gives (nearly) the same segments; rounds can cycle between two such sets.
        if (abs(previous_rms - rms) <= settings.relative_tolerance * rms
                or moved_px < 0.25 * settings.corner_tolerance_px):
            break
        previous_rms = rms
    if segments is None or fit is None or segments.n_segments < settings.min_lines:
        n = 0 if segments is None else segments.n_segments
        return FailedEstimate(
            "insufficient_lines",
            f"{n} straight line(s) of at least {min_length_px:.0f} px; "
            f"{settings.min_lines} needed",
            _support(normalised, segments, half_diagonal_px, k),
        )
    covariance = _statistical_covariance(fit, settings, half_diagonal_px) + _centre_covariance(
        fit, half_diagonal_px, centre_std_px, settings)
    return _result(fit.result, covariance, normalised, segments, half_diagonal_px, iteration,
                   settings)


def _same_segments(a: Segments, b: Segments) -> bool:
    return (a.n_segments == b.n_segments and np.array_equal(a.bounds, b.bounds)
            and np.array_equal(a.point_index, b.point_index))


def _statistical_covariance(fit: _Fit, settings: DistortionParams,
                            half_diagonal_px: float) -> np.ndarray:
    """Covariance of k from the lines themselves, twins counted once.

    The cluster-robust sandwich treats segments as independent clusters.  Two
    corrections make it tell the truth on real photos:

    * twins (the two borders of a 1-4 px cornice, mullion or cable,
      :func:`pair_parallel_twins`) share their errors and form one cluster;
    * with the 6-30 clusters of a real photo the sandwich is biased low, and one
      line that is not quite straight in the scene (a sagging cable, masonry, a
      printed box) moves k more than its point noise says: the one-step jackknife
      over clusters measures that influence directly, and the larger of the two
      (at r = 0.75) is kept.  On realdev/sfm the jackknife raised the share of
      photos whose truth lies within 3 stated sigma (covered radius) from 60 % to
      80 % (``bench/distortion_sfm.py``).
    """
    separation_px = max(2.0 * settings.corner_tolerance_px,
                        settings.twin_separation_fraction * 2.0 * half_diagonal_px)
    # The fit's own (subsampled) points and segments, undistorted by its k.
    undistorted_px = undistort(fit.points, fit.result.k) * half_diagonal_px
    counts = np.bincount(fit.segment_id, minlength=fit.n_segments)
    fitted = Segments(np.arange(len(fit.points)), np.r_[0, np.cumsum(counts)])
    cluster = pair_parallel_twins(undistorted_px, fitted,
                                  max_angle_rad=math.radians(settings.join_angle_deg),
                                  max_separation_px=separation_px)
    problem = RadialProblem(fit.points, fit.segment_id, fit.n_segments)
    sandwich, jackknife = problem.covariances(fit.result.k, fit.result.weight, cluster)
    if not settings.jackknife_covariance:
        return sandwich
    return _larger_covariance(sandwich, jackknife)


def _larger_covariance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The one of two covariances with the larger displacement variance at r = 0.75."""
    basis = np.array([0.75**3, 0.75**5])
    return a if basis @ a @ basis >= basis @ b @ basis else b


def _centre_covariance(
    fit: _Fit, half_diagonal_px: float, centre_std_px: float, settings: DistortionParams,
) -> np.ndarray:
    """Covariance of k caused by the unknown optical centre.

    SPEC fixes the centre at the image centre, but a real unit's optical centre is
    off it (by up to about 1 % of the width).  The fit is repeated with the centre
    moved by one standard deviation along each axis (same points, same robust
    weights); the changes of k, added as independent errors, are part of the
    stated uncertainty.
    """
    if centre_std_px == 0:
        return np.zeros((2, 2))
    shift = centre_std_px / half_diagonal_px
    covariance = np.zeros((2, 2))
    for axis in range(2):
        moved = fit.points.copy()
        moved[:, axis] += shift
        refit = RadialProblem(moved, fit.segment_id, fit.n_segments).solve(
            fit.result.k, pixels_per_unit=half_diagonal_px,
            robust_scale_px=fit.robust_scale_px, weight=fit.result.weight,
            weight_updates=0)
        change = refit.k - fit.result.k
        covariance += np.outer(change, change)
    return covariance


def _straight_segments(
    chains: EdgeChains, undistorted_px: np.ndarray, min_length_px: float,
    min_piece_px: float, settings: DistortionParams,
) -> Segments:
    starts, stops = cut_at_corners(
        undistorted_px, chains.bounds, tolerance_px=settings.corner_tolerance_px,
        # Both counted in traced points: the same lengths whatever the thinning.
        trim_points=-(-settings.corner_trim_points // settings.chain_step_points),
        min_points=math.ceil(min_piece_px / settings.chain_step_points),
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
class _Fit:
    """A fit with the (subsampled) points it used."""

    result: RadialFit
    points: np.ndarray
    segment_id: np.ndarray
    n_segments: int
    robust_scale_px: float


def _fit_without_outliers(
    normalised: np.ndarray, segments: Segments, k: np.ndarray, half_diagonal_px: float,
    floor_px: float, settings: DistortionParams,
) -> tuple[Segments, _Fit]:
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
                               weight_updates=updates)
        fit = _Fit(result, points, segment_id, segments.n_segments, scale_px)
        sigma_px = 1.4826 * float(np.median(np.abs(result.residual_px)))
        scale_px = max(settings.robust_scale_sigmas * sigma_px, 0.01)
        limit = max(settings.outlier_rms_sigmas * sigma_px, floor_px)
        straight = result.segment_rms_px <= limit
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


def _support(
    normalised: np.ndarray, segments: Segments | None, half_diagonal_px: float,
    k: np.ndarray,
) -> LineSupport:
    if segments is None or segments.n_segments == 0:
        return _NO_SUPPORT
    undistorted_px = undistort(normalised, k) * half_diagonal_px
    lengths = segment_lengths(undistorted_px, segments)
    radius = np.sqrt(np.einsum("ij,ij->i", normalised[segments.point_index],
                               normalised[segments.point_index]))
    return LineSupport(
        n_lines=segments.n_segments,
        total_line_length_px=float(lengths.sum()),
        max_radius=float(radius.max()),
    )


def worst_radius_displacement(delta_k1: float, delta_k2: float) -> tuple[float, float]:
    """Largest |delta_k1 r^3 + delta_k2 r^5| over r in [0, 1], and the r where it is.

    The unit is half-diagonals: multiply by the half-diagonal for pixels.  This is
    the accuracy measure of ``bench/distortion.py``.
    """
    radii = np.linspace(0.0, 1.0, 201)
    displacement = np.abs(delta_k1 * radii**3 + delta_k2 * radii**5)
    worst = int(np.argmax(displacement))
    return float(displacement[worst]), float(radii[worst])


def _result(
    fit: RadialFit, covariance: np.ndarray, normalised: np.ndarray, segments: Segments,
    half_diagonal_px: float,
    iterations: int, settings: DistortionParams,
) -> DistortionEstimate | FailedEstimate:
    support = _support(normalised, segments, half_diagonal_px, fit.k)
    if not (fit.success and np.all(np.isfinite(fit.k)) and np.all(np.isfinite(covariance))):
        return FailedEstimate("failed", "the least-squares fit did not converge", support)
    if support.max_radius < settings.min_radius:
        return FailedEstimate(
            "insufficient_lines",
            f"lines reach only radius {support.max_radius:.2f} of the half-diagonal "
            f"(need {settings.min_radius:.2f}): k1, k2 undetermined", support,
        )
    radii = np.linspace(0.0, 1.0, 201)
    basis = np.column_stack([radii**3, radii**5])
    displacement_std = np.sqrt(np.maximum(
        np.einsum("ij,jk,ik->i", basis, covariance, basis), 0.0)) * half_diagonal_px
    worst_std_px = float(displacement_std.max())
    covered_std_px = float(displacement_std[radii <= support.max_radius].max())
    if covered_std_px > settings.max_uncertainty_px:
        return FailedEstimate(
            "insufficient_lines",
            f"lines leave the distortion uncertain by {covered_std_px:.1f} px within the "
            f"radius they cover, r <= {support.max_radius:.2f} "
            f"(limit {settings.max_uncertainty_px:.1f} px)", support,
        )
    k1_std, k2_std = np.sqrt(np.diag(covariance))
    return DistortionEstimate(
        k1=float(fit.k[0]),
        k2=float(fit.k[1]),
        k1_std=float(k1_std),
        k2_std=float(k2_std),
        k1_k2_correlation=float(covariance[0, 1] / (k1_std * k2_std)),
        support=support,
        residual_px=float(np.sqrt(np.mean(fit.residual_px**2))),
        worst_radius_std_px=worst_std_px,
        n_iterations=iterations,
        covered_radius_std_px=covered_std_px,
        corner_displacement_px=float((fit.k[0] + fit.k[1]) * half_diagonal_px),
        corner_displacement_std_px=float(displacement_std[-1]),
        corner_extrapolated=bool(support.max_radius < settings.covered_fraction_corner),
    )


def _parse_params(params: dict) -> DistortionParams:
    known = DistortionParams.__dataclass_fields__
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise AnalysisError(f"unknown parameter(s): {', '.join(unknown)}",
                            code="bad_parameter")
    settings = DistortionParams(**params)
    settings.validate()
    return settings


def _as_luminance_255(gray: np.ndarray) -> np.ndarray:
    """Validate ``gray`` and return it on the 0-255 scale: uint8 as it is (the
    filters read it directly), anything else as float32."""
    if not isinstance(gray, np.ndarray):
        raise AnalysisError(f"gray must be a numpy array, got {type(gray).__name__}",
                            code="bad_input")
    if gray.ndim != 2:
        raise AnalysisError(f"gray must be 2-D (rows, columns), got shape {gray.shape}",
                            code="bad_input")
    if min(gray.shape) < _MIN_SIDE_PX:
        raise AnalysisError(f"gray is {gray.shape[0]}x{gray.shape[1]}: both sides must be "
                            f">= {_MIN_SIDE_PX} px", code="image_too_small")
    if gray.dtype == np.uint8:
        return gray
    if gray.dtype == np.uint16:
        return gray.astype(np.float32) * np.float32(255.0 / 65535.0)
    if np.issubdtype(gray.dtype, np.floating):
        if not np.all(np.isfinite(gray)):
            raise AnalysisError("gray has non-finite values", code="bad_input")
        if gray.min() < 0.0 or gray.max() > 1.0:
            raise AnalysisError("float gray must lie in [0, 1]", code="bad_input")
        return gray.astype(np.float32) * np.float32(255.0)
    raise AnalysisError(f"gray must be uint8, uint16 or float, got {gray.dtype}",
                        code="bad_input")
