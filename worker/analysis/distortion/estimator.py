"""Lens radial distortion k1, k2 of one photo, from its straight lines.

Method: F. Devernay, O. Faugeras, "Straight lines have to be straight", Machine
Vision and Applications 13:14-24, 2001, doi:10.1007/PL00013269, as used for source
camera identification by K. S. Choi, E. Y. Lam, K. K. Y. Wong, Optics Express
14(24):11551, 2006, doi:10.1364/OE.14.011551.

1. Sub-pixel edge points (:mod:`~lensprint.worker.analysis.distortion.edges`).
2. Chains of edge points, cut at corners, joined across small gaps
   (:mod:`lensprint.worker.analysis.distortion.segments`), pieces of one straight line
   grouped at any distance along it under the current estimate
   (:mod:`lensprint.worker.analysis.distortion.grouping`), short lines dropped.
3. k1, k2 minimising the squared distances of undistorted points to their segment's
   line, each divided by the undistortion's stretch across the line so that it is a
   distance in the photo's pixels, where the point noise is
   (:mod:`lensprint.worker.analysis.distortion.radial_fit`), iterated as Devernay does:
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

import numpy as np

from lensprint.worker.analysis.distortion.chains import edge_chains
from lensprint.worker.analysis.distortion.params import DistortionParams, parse_params
from lensprint.worker.analysis.distortion.radial_fit import RadialFit, undistort
from lensprint.worker.analysis.distortion.results import (
    NO_SUPPORT,
    DistortionEstimate,
    FailedEstimate,
    LineSupport,
)
from lensprint.worker.analysis.distortion.segments import EdgeChains, Segments, segment_lengths
from lensprint.worker.analysis.distortion.selection import (
    SampledFit,
    fit_without_outliers,
    same_segments,
    straight_segments,
)
from lensprint.worker.analysis.distortion.uncertainty import (
    centre_covariance,
    statistical_covariance,
    worst_radius_displacement,
)
from lensprint.worker.analysis.errors import AnalysisError

# Smallest image side the estimator accepts: below it no line is long enough.
_MIN_SIDE_PX = 64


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
    settings = parse_params(params)
    image = _as_luminance_255(gray)
    n_rows, n_cols = image.shape
    half_diagonal_px = math.hypot(n_cols, n_rows) / 2.0
    centre = np.array([(n_rows - 1) / 2.0, (n_cols - 1) / 2.0])
    min_length_px = settings.min_length_fraction * 2.0 * half_diagonal_px
    # The loop below reads one tolerance in pixels and one reduction: this image's.
    settings = dataclasses.replace(settings, corner_tolerance_px=max(
        settings.corner_tolerance_px,
        settings.corner_tolerance_fraction * 2.0 * half_diagonal_px),
        detection_downsample=settings.detection_factor(n_rows, n_cols))
    min_piece_px = min(settings.min_piece_fraction, settings.min_length_fraction) * (
        2.0 * half_diagonal_px)
    cut_piece_px = min(settings.cut_piece_fraction, settings.min_length_fraction) * (
        2.0 * half_diagonal_px)

    chains = edge_chains(image, min_piece_px, settings)
    if chains.n_chains == 0:
        return FailedEstimate("insufficient_lines", "no edge chain as long as the "
                              f"minimum piece length ({min_piece_px:.0f} px)", NO_SUPPORT)
    # Fit in centred coordinates divided by the half-diagonal (SPEC section 1).
    normalised = (chains.points_px - centre) / half_diagonal_px
    centre_std_px = settings.centre_uncertainty_fraction * max(n_rows, n_cols)
    return _iterate(chains, normalised, half_diagonal_px, min_length_px, cut_piece_px,
                    centre_std_px, settings)


def _iterate(
    chains: EdgeChains,
    normalised: np.ndarray,
    half_diagonal_px: float,
    min_length_px: float,
    cut_piece_px: float,
    centre_std_px: float,
    settings: DistortionParams,
) -> DistortionEstimate | FailedEstimate:
    """Devernay's loop: cut and select in the undistorted geometry, fit, repeat."""
    k = np.zeros(2)
    # Point-noise variance taken out of the scatters (normalised units): measured
    # by the last round's fit, none in the first (RadialProblem.solve).
    noise_var = 0.0
    previous_rms = math.inf
    fit: SampledFit | None = None
    segments: Segments | None = None
    previous_candidates: Segments | None = None
    iteration = 0
    for iteration in range(1, settings.max_iterations + 1):
        undistorted_px = undistort(normalised, k) * half_diagonal_px
        candidates = straight_segments(chains, undistorted_px, min_length_px, cut_piece_px,
                                        settings)
        # The same segments as last round (same outlier floor): the fit would find
        # the same k again (to well under 0.01 px), so the loop has converged.
        if (iteration > 2 and previous_candidates is not None
                and same_segments(candidates, previous_candidates)):
            break
        previous_candidates = segments = candidates
        if segments.n_segments < settings.min_lines:
            break
        # First round: k = 0 leaves every line bent by the true distortion, so only
        # grossly curved segments may go; later rounds judge against the estimate.
        floor_px = settings.first_outlier_floor_px if iteration == 1 else (
            settings.outlier_rms_floor_px)
        segments, fit = fit_without_outliers(normalised, segments, k, half_diagonal_px,
                                             floor_px, settings, noise_var)
        moved_px = worst_radius_displacement(*(fit.result.k - k))[0] * half_diagonal_px
        k = fit.result.k
        rms = float(np.sqrt(np.mean(fit.result.residual_px**2)))
        if settings.noise_bias_correction:
            noise_var = (1.4826 * float(np.median(np.abs(fit.result.residual_px)))
                         / half_diagonal_px) ** 2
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
    covariance = statistical_covariance(fit, settings, half_diagonal_px) + centre_covariance(
        fit, half_diagonal_px, centre_std_px, settings)
    return _result(fit.result, covariance, normalised, segments, half_diagonal_px, iteration,
                   settings)



def _support(
    normalised: np.ndarray, segments: Segments | None, half_diagonal_px: float,
    k: np.ndarray,
) -> LineSupport:
    if segments is None or segments.n_segments == 0:
        return NO_SUPPORT
    undistorted_px = undistort(normalised, k) * half_diagonal_px
    lengths = segment_lengths(undistorted_px, segments)
    radius = np.sqrt(np.einsum("ij,ij->i", normalised[segments.point_index],
                               normalised[segments.point_index]))
    return LineSupport(
        n_lines=segments.n_segments,
        total_line_length_px=float(lengths.sum()),
        max_radius=float(radius.max()),
    )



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
