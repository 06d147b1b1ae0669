"""Uncertainty of k1, k2: cluster-robust and jackknife covariances over lines,
the unknown optical centre, and the displacement at the worst radius."""

from __future__ import annotations

import math

import numpy as np

from lensprint.worker.analysis.distortion.grouping import pair_parallel_twins
from lensprint.worker.analysis.distortion.params import DistortionParams
from lensprint.worker.analysis.distortion.radial_fit import (
    RadialProblem,
    cluster_covariances,
    undistort,
)
from lensprint.worker.analysis.distortion.segments import Segments
from lensprint.worker.analysis.distortion.selection import SampledFit


def statistical_covariance(fit: SampledFit, settings: DistortionParams,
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
      80 % (``bench/distortion_sfm.py``);
    * errors shared by a region of the frame (the edges of one curled sheet, a
      relief, a shifted optical centre) escape both: the jackknife over angular
      sectors (``sector_jackknife_sectors``) is kept where larger.  On the held-out
      cameras of realdev/sfm it raised the truth within 3 stated sigma from 83 %
      to 97 %.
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
    problem = fit.problem if fit.problem is not None else RadialProblem(
        fit.points, fit.segment_id, fit.n_segments)
    # One set of per-segment terms at the fit, summed by twins and by sectors.
    terms = problem.segment_terms(fit.result.k, fit.result.weight, fit.noise_var,
                                  fit.geometric)
    sandwich, jackknife = cluster_covariances(terms, cluster)
    if not settings.jackknife_covariance:
        return sandwich
    covariance = _larger_covariance(sandwich, jackknife)
    if settings.sector_jackknife_sectors:
        sector = _sector_of_segments(fit, settings.sector_jackknife_sectors)
        _, by_sector = cluster_covariances(terms, sector,
                                           settings.sector_min_remaining_information)
        covariance = _larger_covariance(covariance, by_sector)
    return covariance


def _sector_of_segments(fit: SampledFit, n_sectors: int) -> np.ndarray:
    """Compact index of the angular sector (about the image centre) holding each
    segment's centroid.

    Errors that are not independent from line to line but shared by a region of
    the frame, such as the edges of one curved object (a toy, a relief, a sagging
    awning) or a shift of the optical centre, move k together: leaving out a whole
    sector at a time (a grouped jackknife, Efron & Stein 1981) shows how far k
    rests on one region.
    """
    counts = np.maximum(np.bincount(fit.segment_id, minlength=fit.n_segments), 1)
    centroid = np.stack([np.bincount(fit.segment_id, fit.points[:, axis], fit.n_segments)
                         for axis in range(2)], axis=1) / counts[:, None]
    angle = np.arctan2(centroid[:, 0], centroid[:, 1]) + math.pi
    sector = np.minimum((angle * n_sectors / (2.0 * math.pi)).astype(np.int64), n_sectors - 1)
    return np.unique(sector, return_inverse=True)[1].reshape(-1)


def _larger_covariance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The one of two covariances with the larger displacement variance at r = 0.75."""
    basis = np.array([0.75**3, 0.75**5])
    return a if basis @ a @ basis >= basis @ b @ basis else b


def centre_covariance(
    fit: SampledFit, half_diagonal_px: float, centre_std_px: float, settings: DistortionParams,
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
            weight_updates=0, noise_var=fit.noise_var, geometric=fit.geometric)
        change = refit.k - fit.result.k
        covariance += np.outer(change, change)
    return covariance



def worst_radius_displacement(delta_k1: float, delta_k2: float) -> tuple[float, float]:
    """Largest |delta_k1 r^3 + delta_k2 r^5| over r in [0, 1], and the r where it is.

    The unit is half-diagonals: multiply by the half-diagonal for pixels.  This is
    the accuracy measure of ``bench/distortion.py``.
    """
    radii = np.linspace(0.0, 1.0, 201)
    displacement = np.abs(delta_k1 * radii**3 + delta_k2 * radii**5)
    worst = int(np.argmax(displacement))
    return float(displacement[worst]), float(radii[worst])
