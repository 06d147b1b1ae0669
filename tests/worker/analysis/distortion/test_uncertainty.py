"""Tests of the uncertainty of k: the jackknife over sectors of the frame, and its
replicates that leave k unidentified."""

from __future__ import annotations

import math

import numpy as np

from lensprint.worker.analysis.distortion.radial_fit import (
    RadialProblem,
    _identified_without,
    cluster_covariances,
)
from lensprint.worker.analysis.distortion.selection import SampledFit
from lensprint.worker.analysis.distortion.uncertainty import _sector_of_segments

_K_TRUE = np.array([0.05, -0.01])
_PPU = 1000.0  # pixels per normalised unit


def _distort(undistorted: np.ndarray) -> np.ndarray:
    """Invert r_u = r_d (1 + k1 r_d^2 + k2 r_d^4) by fixed-point iteration."""
    distorted = undistorted.copy()
    for _ in range(60):
        r2 = np.sum(distorted**2, axis=1)
        distorted = undistorted / (1 + _K_TRUE[0] * r2 + _K_TRUE[1] * r2**2)[:, None]
    return distorted


def _scene(seed: int, bow: float) -> tuple[np.ndarray, np.ndarray, int]:
    """36 lines over the frame, each in its own place; the lines whose centre lies
    right of the image centre bow outwards by ``bow`` (normalised units) at their
    middle, as the edges of one curled sheet of paper do: the same error for a
    whole region of the frame, not an independent one per line."""
    rng = np.random.default_rng(seed)
    points, ids = [], []
    for line in range(36):
        centre = rng.uniform(-0.55, 0.55, 2)
        angle = rng.uniform(0, math.pi)
        direction = np.array([math.cos(angle), math.sin(angle)])
        normal = np.array([-direction[1], direction[0]])
        if normal @ centre < 0:
            normal = -normal
        t = np.linspace(-0.3, 0.3, 80)
        undistorted = centre + t[:, None] * direction
        if centre[1] > 0:
            undistorted += (bow * (1 - (t / 0.3) ** 2))[:, None] * normal
        distorted = _distort(undistorted) + rng.normal(0, 2e-4, (len(t), 2))
        points.append(distorted)
        ids.append(np.full(len(t), line))
    return np.concatenate(points), np.concatenate(ids), 36


def _std_at(covariance: np.ndarray, radius: float) -> float:
    basis = np.array([radius**3, radius**5])
    return float(np.sqrt(basis @ covariance @ basis))


def _coverage(bow: float, seeds=range(12)) -> tuple[int, int, list[float]]:
    """Seeds whose truth (displacement at r = 0.75) lies within 3 stated sigma, by
    line (the larger of sandwich and line jackknife) and with the sector jackknife
    (6 sectors) taken when larger, and the ratio of the two sigmas."""
    by_line_ok = by_sector_ok = 0
    ratios = []
    basis = np.array([0.75**3, 0.75**5])
    for seed in seeds:
        points, ids, n = _scene(seed, bow)
        problem = RadialProblem(points, ids, n)
        fit = problem.solve(np.zeros(2), pixels_per_unit=_PPU, robust_scale_px=0.5)
        sandwich, by_line = problem.covariances(fit.k, fit.weight)
        sectors = _sector_of_segments(SampledFit(fit, points, ids, n, 0.5), 6)
        _, by_sector = problem.covariances(fit.k, fit.weight, sectors)
        line_std = max(_std_at(sandwich, 0.75), _std_at(by_line, 0.75))
        sector_std = max(line_std, _std_at(by_sector, 0.75))
        error = abs(float(basis @ (fit.k - _K_TRUE)))
        by_line_ok += error < 3 * line_std
        by_sector_ok += error < 3 * sector_std
        ratios.append(sector_std / line_std)
    return by_line_ok, by_sector_ok, ratios


def test_sectors_are_compact_indices_of_the_segment_centroids():
    # Centroids in the four quadrants (row, column), the last beside the first:
    # with 4 sectors, four distinct sectors numbered 0..3.
    centroids = np.array([[0.3, 0.3], [0.3, -0.3], [-0.3, -0.3], [-0.3, 0.3], [0.25, 0.35]])
    points = np.repeat(centroids, 3, axis=0)
    ids = np.repeat(np.arange(5), 3)
    fit = SampledFit(None, points, ids, 5, 1.0)
    sector = _sector_of_segments(fit, 4)
    assert sorted(sector[:4].tolist()) == [0, 1, 2, 3]
    assert sector[0] == sector[4]
    # Two sectors only: compact numbering still.
    assert sorted(set(_sector_of_segments(fit, 2).tolist())) == [0, 1]


def test_an_error_shared_by_one_region_is_covered_by_the_sector_jackknife():
    """A bow shared by every line of one half of the frame moves k as one error.
    Counted line by line (sandwich, line jackknife) the truth falls outside 3 stated
    sigma on (nearly) every seed; left out a sector at a time, the spread covers it."""
    by_line_ok, by_sector_ok, _ = _coverage(bow=0.0015)
    assert by_line_ok <= 2
    assert by_sector_ok >= 9


def test_without_a_shared_error_the_sector_jackknife_changes_little():
    by_line_ok, by_sector_ok, ratios = _coverage(bow=0.0)
    assert by_line_ok >= 10 and by_sector_ok >= by_line_ok
    assert float(np.median(ratios)) < 1.2


def _one_sector_scene(seed: int) -> tuple[np.ndarray, np.ndarray, int]:
    """24 short lines near the centre, where r^3 and r^5 are tiny, and 3 long lines
    across the radius at r ~ 0.8 in one sector only: that sector alone says how
    large k is."""
    rng = np.random.default_rng(seed)
    lines = [(rng.uniform(-0.25, 0.25, 2), rng.uniform(0, math.pi), 0.12) for _ in range(24)]
    lines += [(np.array([rng.uniform(-0.15, 0.15), 0.75 + 0.05 * i]),
               rng.uniform(-0.05, 0.05), 0.3) for i in range(3)]
    points, ids = [], []
    for line, (centre, angle, half) in enumerate(lines):
        t = np.linspace(-half, half, 80)
        undistorted = centre + t[:, None] * np.array([math.cos(angle), math.sin(angle)])
        points.append(_distort(undistorted) + rng.normal(0, 2e-4, (len(t), 2)))
        ids.append(np.full(len(t), line))
    return np.concatenate(points), np.concatenate(ids), len(lines)


def test_a_sector_that_alone_identifies_k_gives_no_jackknife_replicate():
    """Left out, the far sector leaves k unidentified: its one-step move, magnified
    by 1 / (1 - lambda), stated 12x the line-level sigma (realdev A10 photos: 30-320
    px where the error was 4-5 px).  Below 0.5 % of the information left, the
    replicate is dropped and the other sectors' jackknife remains."""
    points, ids, n = _one_sector_scene(1)
    problem = RadialProblem(points, ids, n)
    fit = problem.solve(np.zeros(2), pixels_per_unit=_PPU, robust_scale_px=0.5)
    terms = problem.segment_terms(fit.k, fit.weight)
    _, by_line = cluster_covariances(terms)
    sectors = _sector_of_segments(SampledFit(fit, points, ids, n, 0.5), 6)
    _, every_sector = cluster_covariances(terms, sectors)
    _, identified = cluster_covariances(terms, sectors, 0.005)
    line_std = _std_at(by_line, 0.75)
    assert _std_at(every_sector, 0.75) > 10 * line_std
    assert _std_at(identified, 0.75) < line_std
    # Only the far lines' sector goes: its replicate leaves < 0.5 % in some direction.
    sector_bread = np.zeros((sectors.max() + 1, 2, 2))
    np.add.at(sector_bread, sectors, terms[0])
    kept = _identified_without(sector_bread, sector_bread.sum(axis=0), 0.005)
    assert kept.sum() == len(kept) - 1
    assert not kept[sectors[-1]]
    # 0 keeps every replicate: the jackknife of distortion-4.
    np.testing.assert_array_equal(cluster_covariances(terms, sectors, 0.0)[1], every_sector)
