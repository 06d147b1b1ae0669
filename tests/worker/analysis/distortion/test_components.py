"""Tests of the estimator's components: the moment-based Gauss-Newton fit against
scipy's least squares, half-resolution detection against full resolution, the
vectorised corner cuts against OpenCV, joins and chain thinning."""

from __future__ import annotations

import itertools
import math

import cv2
import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from lensprint.worker.analysis.distortion import (
    edges,
    estimate_distortion,
    worst_radius_displacement,
)
from lensprint.worker.analysis.distortion.edges import detect_subpixel_edges, refine_along_gradient
from lensprint.worker.analysis.distortion.radial_fit import (
    RadialProblem,
    _solve_2x2,
    fit_radial_distortion,
)
from lensprint.worker.analysis.distortion.segments import (
    component_labels,
    cut_at_corners,
    join_collinear,
    trace_edge_chains,
)
from tests.worker.analysis.distortion.test_estimator import render


def _line_problem(seed: int, k_true=(0.05, -0.01), n_lines: int = 12, n_per: int = 60,
                  noise: float = 2e-4, outliers: int = 6):
    """Distorted points of straight lines (normalised units), with a few gross outliers."""
    rng = np.random.default_rng(seed)
    points, ids = [], []
    for line in range(n_lines):
        angle = rng.uniform(0, math.pi)
        offset = rng.uniform(-0.6, 0.6)
        direction = np.array([math.cos(angle), math.sin(angle)])
        normal = np.array([-direction[1], direction[0]])
        t = np.linspace(-0.7, 0.7, n_per)
        undistorted = offset * normal + t[:, None] * direction
        # Invert r_u = r_d (1 + k1 r_d^2 + k2 r_d^4) by fixed-point iteration.
        distorted = undistorted.copy()
        for _ in range(50):
            r2 = np.sum(distorted**2, axis=1)
            distorted = undistorted / (1 + k_true[0] * r2 + k_true[1] * r2**2)[:, None]
        distorted += rng.normal(0, noise, distorted.shape)
        bad = rng.choice(n_per, outliers if line % 3 == 0 else 0, replace=False)
        distorted[bad] += normal * 20 * noise
        points.append(distorted)
        ids.append(np.full(n_per, line))
    return np.concatenate(points), np.concatenate(ids), n_lines


def test_gauss_newton_matches_scipy_least_squares():
    """Same soft-L1 optimum as scipy over k and every line (angle, offset) jointly."""
    points, ids, n_lines = _line_problem(seed=5)
    ppu, scale = 1000.0, 0.5
    fit = fit_radial_distortion(points, ids, n_lines, k_start=np.zeros(2),
                                pixels_per_unit=ppu, robust_scale_px=scale,
                                tolerance=1e-12)
    assert fit.success
    r2 = np.sum(points**2, axis=1)

    def residuals(x):
        u = points * (1 + x[0] * r2 + x[1] * r2**2)[:, None]
        angle, offset = x[2::2][ids], x[3::2][ids]
        return ppu * (u[:, 0] * np.cos(angle) + u[:, 1] * np.sin(angle) - offset)

    start = []
    for line in range(n_lines):
        p = points[ids == line]
        d = p[-1] - p[0]
        angle = math.atan2(d[0], -d[1])
        start += [angle, float(np.mean(p[:, 0] * math.cos(angle) + p[:, 1] * math.sin(angle)))]
    reference = least_squares(residuals, np.r_[0.0, 0.0, start], loss="soft_l1",
                              f_scale=scale, xtol=1e-14, ftol=1e-14, gtol=1e-14)
    assert reference.success
    np.testing.assert_allclose(fit.k, reference.x[:2], atol=1e-7)
    # The residuals are the same distances (up to the sign of the normal).
    np.testing.assert_allclose(np.abs(fit.residual_px), np.abs(reference.fun), atol=1e-4)
    # Sanity: the truth is recovered within a few stated sigma.
    std = np.sqrt(np.diag(fit.covariance))
    assert np.all(np.abs(fit.k - [0.05, -0.01]) < 4 * std)


def test_two_by_two_solve_matches_numpy_and_refuses_a_singular_matrix():
    rng = np.random.default_rng(13)
    for _ in range(200):
        # Gauss-Newton matrices of k1, k2 are symmetric and strongly correlated.
        a = rng.normal(size=(5, 2)) @ np.diag([1.0, 10.0 ** rng.uniform(-3, 3)])
        matrix = a.T @ a
        rhs = rng.normal(size=2)
        expected = np.linalg.solve(matrix, rhs)
        np.testing.assert_allclose(_solve_2x2(matrix, rhs), expected, rtol=1e-9,
                                   atol=1e-12 * np.abs(expected).max())
        np.testing.assert_allclose(_solve_2x2(matrix, rhs, negate=True), -expected,
                                   rtol=1e-9, atol=1e-12 * np.abs(expected).max())
    assert np.isnan(_solve_2x2(np.ones((2, 2)), np.ones(2))).all()
    assert np.isnan(_solve_2x2(np.full((2, 2), np.inf), np.ones(2))).all()


def test_problem_select_equals_fresh_problem():
    points, ids, n_lines = _line_problem(seed=6)
    keep = np.arange(n_lines) % 4 != 1
    rows = keep[ids]
    fresh = RadialProblem(points[rows], (np.cumsum(keep) - 1)[ids[rows]], int(keep.sum()))
    selected = RadialProblem(points, ids, n_lines).select(keep)
    kwargs = {"pixels_per_unit": 1000.0, "robust_scale_px": 0.5}
    a = fresh.solve(np.zeros(2), **kwargs)
    b = selected.solve(np.zeros(2), **kwargs)
    np.testing.assert_allclose(a.k, b.k, atol=1e-10)
    np.testing.assert_allclose(a.covariance, b.covariance, rtol=1e-6)


def test_refinement_finds_a_known_edge():
    """A blurred vertical step at column 40.3: points started 0.8 px off land on it."""
    cols = np.arange(100, dtype=np.float64)
    from scipy.special import erf
    row_profile = 60 + 120 * 0.5 * (1 + erf((cols - 40.3) / (1.5 * math.sqrt(2))))
    image = np.tile(row_profile, (50, 1)).astype(np.float32)
    start = np.column_stack([np.arange(10, 40, dtype=float), np.full(30, 39.5)])
    gradient = np.tile([0.0, 1.0], (30, 1))
    refined = refine_along_gradient(image, start, gradient)
    np.testing.assert_allclose(refined[:, 1], 40.3, atol=0.03)
    np.testing.assert_allclose(refined[:, 0], start[:, 0])


def test_half_resolution_detection_matches_full_resolution():
    width, height = 800, 600
    image = render(0.05, -0.01, seed=21, width=width, height=height)
    half = estimate_distortion(image)  # default: detect at half resolution
    full = estimate_distortion(image, detection_downsample=1)
    assert half and full
    difference, _ = worst_radius_displacement(half.k1 - full.k1, half.k2 - full.k2)
    difference_px = difference * math.hypot(width, height) / 2
    combined_std = math.hypot(half.worst_radius_std_px, full.worst_radius_std_px)
    assert difference_px < max(2.0 * combined_std, 0.3), (half, full)
    truth, _ = worst_radius_displacement(half.k1 - 0.05, half.k2 + 0.01)
    assert truth * math.hypot(width, height) / 2 < 1.0


def _polyline(corners, spacing=1.0):
    """Points every ``spacing`` px along the polyline through ``corners``."""
    pieces = []
    for a, b in itertools.pairwise(np.asarray(corners, dtype=float)):
        n = max(int(np.hypot(*(b - a)) / spacing), 1)
        pieces.append(a + (b - a) * np.arange(n)[:, None] / n)
    pieces.append(np.asarray(corners[-1], dtype=float)[None])
    return np.concatenate(pieces)


def test_corner_cuts_match_opencv_douglas_peucker():
    """All chains at once give the vertices cv2.approxPolyDP gives chain by chain."""
    rng = np.random.default_rng(3)
    chains = [
        _polyline([(0, 0), (0, 80)]),                    # straight: no cut
        _polyline([(0, 0), (60, 0), (60, 70)]),          # one corner
        _polyline([(5, 5), (50, 40), (10, 90), (80, 120)]),  # two corners
    ]
    chains = [c + rng.normal(0, 0.05, c.shape) for c in chains]
    points = np.concatenate(chains)
    bounds = np.r_[0, np.cumsum([len(c) for c in chains])]
    starts, stops = cut_at_corners(points, bounds, tolerance_px=1.0, trim_points=0)
    expected = []
    for begin, chain in zip(bounds[:-1], chains, strict=True):
        vertices = cv2.approxPolyDP(chain.astype(np.float32).reshape(-1, 1, 2), 1.0, False)
        position = [int(np.argmin(np.hypot(*(chain - v).T))) for v in vertices.reshape(-1, 2)]
        expected += [(begin + a, begin + b) for a, b in itertools.pairwise(position)]
    assert list(zip(starts.tolist(), stops.tolist(), strict=True)) == expected
    # Trimmed and length-filtered: short pieces are not returned.
    starts, stops = cut_at_corners(points, bounds, tolerance_px=1.0, trim_points=2,
                                   min_points=65)
    assert np.all(stops - starts >= 65)
    assert len(starts) == 3  # the straight chain, the corner's 70 px leg, the last leg


def test_join_merges_a_broken_line_but_not_a_bent_pair():
    """Two halves of one line with a gap are joined; a kinked pair is not."""
    line = _polyline([(10, 0), (10, 200)])
    kinked = _polyline([(50, 0), (50, 100)])
    kinked = np.concatenate([kinked, _polyline([(50, 106), (54, 200)])])
    points = np.concatenate([line, kinked])
    n_line = len(line)
    gap = 4
    first_half = n_line // 2 - gap
    starts = np.array([0, n_line // 2 + gap, n_line, n_line + 101])
    stops = np.array([first_half, n_line, n_line + 101, len(points)])
    segments = join_collinear(points, starts, stops, max_gap_px=20.0,
                              max_angle_rad=math.radians(5.0), tolerance_px=1.0)
    assert segments.n_segments == 3
    sizes = sorted(np.diff(segments.bounds).tolist())
    assert sizes[-1] == (stops[0] - starts[0]) + (stops[1] - starts[1])


def test_tracing_keeps_every_nth_point_of_each_chain():
    """A one-pixel-wide line traced whole and thinned to every third pixel."""
    image = np.zeros((40, 60), np.float32)
    image[20:, :] = 200.0
    edges = detect_subpixel_edges(image, low_threshold=20.0, high_threshold=50.0)
    whole = trace_edge_chains(edges, min_points=30)
    thinned = trace_edge_chains(edges, min_points=30, step=3)
    assert whole.n_chains == thinned.n_chains == 1
    np.testing.assert_array_equal(thinned.points_px, whole.points_px[::3])
    np.testing.assert_array_equal(thinned.gradient, whole.gradient[::3])
    np.testing.assert_array_equal(thinned.bounds, [0, len(whole.points_px[::3])])


def test_refinement_takes_more_points_than_one_opencv_remap(monkeypatch):
    """cv2.remap maps are limited to 2^15 rows: long point lists are refined in
    blocks of map rows (made small here so that 70,000 points need many), with the
    same result as in one map."""
    cols = np.arange(100, dtype=np.float64)
    from scipy.special import erf
    row_profile = 60 + 120 * 0.5 * (1 + erf((cols - 40.3) / (1.5 * math.sqrt(2))))
    image = np.tile(row_profile, (50, 1)).astype(np.float32)
    rows = np.linspace(10, 40, 70_000)
    start = np.column_stack([rows, np.full(len(rows), 39.5)])
    gradient = np.tile([0.0, 1.0], (len(rows), 1))
    whole = refine_along_gradient(image, start, gradient)
    np.testing.assert_allclose(whole[:, 1], 40.3, atol=0.03)
    monkeypatch.setattr(edges, "_REMAP_ROWS", 16)
    np.testing.assert_array_equal(refine_along_gradient(image, start, gradient), whole)


def test_component_labels_match_scipy_connected_components():
    """Same labels, numbered the same way (the joins' segment order depends on it),
    on random graphs, long paths in shuffled order and graphs with lone nodes."""
    rng = np.random.default_rng(13)
    for trial in range(300):
        n = int(rng.integers(1, 200))
        if trial % 3 == 0:
            path = rng.permutation(n)
            a, b = path[:-1], path[1:]
            keep = rng.random(len(a)) < 0.9
            a, b = a[keep], b[keep]
        else:
            m = int(rng.integers(1, 2 * n + 2))
            a, b = rng.integers(0, n, m), rng.integers(0, n, m)
        expected = connected_components(
            coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n)), directed=False)[1]
        np.testing.assert_array_equal(component_labels(n, a, b), expected)


def test_twins_counted_as_one_cluster_do_not_halve_the_uncertainty():
    """Every line seen twice (both borders of a thin ridge, here exact copies): as
    independent segments the sandwich variance halves, a claim the image does not
    support; as clusters of two it stays the single-copy variance."""
    points, ids, n_lines = _line_problem(seed=8, outliers=0)
    kwargs = {"pixels_per_unit": 1000.0, "robust_scale_px": 0.5, "tolerance": 1e-12}
    single = fit_radial_distortion(points, ids, n_lines, k_start=np.zeros(2), **kwargs)
    twice_ids = np.concatenate([2 * ids, 2 * ids + 1])
    order = np.argsort(twice_ids, kind="stable")
    twice_points = np.concatenate([points, points])[order]
    twice_ids = twice_ids[order]
    problem = RadialProblem(twice_points, twice_ids, 2 * n_lines)
    twice = problem.solve(np.zeros(2), **kwargs)
    np.testing.assert_allclose(twice.k, single.k, atol=1e-9)
    weight = twice.weight
    unclustered, _ = problem.covariances(twice.k, weight)
    clustered, jackknife = problem.covariances(twice.k, weight,
                                               np.arange(2 * n_lines) // 2)
    one, one_jackknife = RadialProblem(points, ids, n_lines).covariances(single.k,
                                                                        single.weight)
    np.testing.assert_allclose(clustered, one, rtol=1e-6)
    np.testing.assert_allclose(jackknife, one_jackknife, rtol=1e-6)
    assert np.trace(unclustered) < 0.6 * np.trace(one)


def _short_lines_problem(seed: int, k_true: np.ndarray, noise: float) -> RadialProblem:
    """36 short straight lines seen through ``k_true``, with isotropic point noise
    (normalised units; 1000 px per unit)."""
    rng = np.random.default_rng(seed)
    points, ids = [], []
    for line in range(36):
        centre = rng.uniform(-0.55, 0.55, 2)
        angle = rng.uniform(0, math.pi)
        t = np.linspace(-0.3, 0.3, 80)
        undistorted = centre + t[:, None] * np.array([math.cos(angle), math.sin(angle)])
        distorted = undistorted.copy()
        for _ in range(60):
            r2 = np.sum(distorted**2, axis=1)
            distorted = undistorted / (1 + k_true[0] * r2 + k_true[1] * r2**2)[:, None]
        points.append(distorted + rng.normal(0, noise, distorted.shape))
        ids.append(np.full(len(t), line))
    return RadialProblem(np.concatenate(points), np.concatenate(ids), 36)


def test_point_noise_no_longer_attenuates_k():
    """Least squares on noisy points shrinks k towards 0 by a term in sigma^2 (the
    regressors p r^2, p r^4 are noisy): over 30 seeded scenes of 36 short lines with
    0.4 px of noise the displacement at r = 0.75 comes out low by several standard
    errors.  With the noise's share taken out of the scatters (sigma from the
    residuals, as the estimator does) the mean error is within 3 standard errors."""
    basis = np.array([0.75**3, 0.75**5])
    k_true = np.array([0.05, -0.01])
    plain, corrected = [], []
    for seed in range(30):
        problem = _short_lines_problem(seed, k_true, 4e-4)
        kwargs = {"pixels_per_unit": 1000.0, "robust_scale_px": 0.5}
        first = problem.solve(np.zeros(2), **kwargs)
        sigma = 1.4826 * float(np.median(np.abs(first.residual_px))) / 1000.0
        second = problem.solve(first.k, noise_var=sigma**2, **kwargs)
        plain.append(basis @ (first.k - k_true))
        corrected.append(basis @ (second.k - k_true))
    standard_error = np.std(plain) / math.sqrt(len(plain))
    assert np.mean(plain) < -3 * standard_error
    assert abs(np.mean(corrected)) < 3 * np.std(corrected) / math.sqrt(len(corrected))


@pytest.mark.parametrize(("k_true", "noise"), [((0.05, -0.01), 4e-4), ((0.15, -0.03), 8e-4)])
def test_geometric_residuals_remove_the_bias_towards_less_barrel(k_true, noise):
    """Residuals in the undistorted geometry magnify the point noise where the
    correction stretches the frame, so the plain fit lands on less barrel (at
    k = (0.15, -0.03) and 0.8 px: -3.7 px at r = 0.75, 15 standard errors).  The
    geometric (Sampson-type) cost needs no estimate of sigma: its mean error is
    within 3 standard errors, with the estimator's schedule of three robust
    reweightings, while the noise-corrected score with sigma from the residuals
    overshoots at the larger k (+2.8 px).  Its error bars are as honest as the
    plain fit's (the sandwich alone states 0.55-0.7 of the scatter over seeds on
    these lines, for both; the estimator adds the jackknives)."""
    basis = np.array([0.75**3, 0.75**5])
    k_true = np.array(k_true)
    kwargs = {"pixels_per_unit": 1000.0, "robust_scale_px": 0.5}
    plain, geometric, plain_stated, stated = [], [], [], []
    for seed in range(30):
        problem = _short_lines_problem(seed, k_true, noise)
        first = problem.solve(np.zeros(2), weight_updates=3, **kwargs)
        plain.append(basis @ (first.k - k_true))
        plain_stated.append(math.sqrt(basis @ first.covariance @ basis))
        fit = problem.solve(np.zeros(2), geometric=True, weight_updates=3, **kwargs)
        assert fit.success
        geometric.append(basis @ (fit.k - k_true))
        stated.append(math.sqrt(basis @ fit.covariance @ basis))
        # The covariances recomputed for the jackknife agree with the fit's own
        # (whose factors were taken at the last reweighting, near the final k).
        sandwich, _ = problem.covariances(fit.k, fit.weight, geometric=True)
        np.testing.assert_allclose(sandwich, fit.covariance, rtol=1e-2)
    plain_se = np.std(plain) / math.sqrt(len(plain))
    geometric_se = np.std(geometric) / math.sqrt(len(geometric))
    assert np.mean(plain) < -3 * plain_se
    assert abs(np.mean(geometric)) < 3 * geometric_se
    plain_honesty = np.median(plain_stated) / np.std(plain)
    assert np.median(stated) / np.std(geometric) > 0.9 * plain_honesty
