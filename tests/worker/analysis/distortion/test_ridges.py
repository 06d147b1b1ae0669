"""Tests of the thin-bar (ridge) detector: one sub-pixel centre line per bar, dark or
bright, no bar beside a sharpened step, and thin-line scenes measured with it."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from lensprint.worker.analysis.distortion import estimate_distortion, worst_radius_displacement
from lensprint.worker.analysis.distortion.ridges import detect_ridges, refine_ridge_centre
from lensprint.worker.analysis.distortion.segments import trace_edge_chains
from lensprint.worker.analysis.errors import AnalysisError

_THRESHOLDS = {"smoothing_sigma_px": 1.0, "low_threshold": 3.75, "high_threshold": 9.375}


def _slanted_bar(width_px: float, dark: bool, supersample: int = 8) -> tuple[np.ndarray, float,
                                                                             float]:
    """A 200x300 image with a bar ``width_px`` wide along row = a + b * column
    (pixel centres at integer coordinates), area-rendered; returns (image, a, b)."""
    a, b = 100.3, 0.05
    rows, cols = np.mgrid[0:200 * supersample, 0:300 * supersample]
    # Sample centres in pixel coordinates (pixel i spans [i - 0.5, i + 0.5)).
    row = (rows + 0.5) / supersample - 0.5
    col = (cols + 0.5) / supersample - 0.5
    inside = np.abs(row - (a + b * col)) * math.cos(math.atan(b)) < width_px / 2
    fine = np.where(inside, 60.0, 200.0) if dark else np.where(inside, 200.0, 60.0)
    image = fine.reshape(200, supersample, 300, supersample).mean(axis=(1, 3))
    return image.astype(np.float32), a, b


@pytest.mark.parametrize("dark", [True, False])
@pytest.mark.parametrize("width_px", [1.0, 2.5])
def test_a_thin_bar_is_one_centre_line_at_sub_pixel_accuracy(dark, width_px):
    image, a, b = _slanted_bar(width_px, dark)
    ridges = detect_ridges(image, **_THRESHOLDS)
    chains = trace_edge_chains(ridges, min_points=20)
    assert chains.n_chains == 1
    assert len(chains.points_px) > 250
    error = chains.points_px[:, 0] - (a + b * chains.points_px[:, 1])
    assert abs(error.mean()) < 0.05
    # The second-order Taylor model locks slightly to the pixel grid on a 1 px bar
    # (+-0.07 px, periodic along the line, so it averages out in a line fit).
    assert error.std() < 0.06
    assert np.abs(error).max() < 0.1
    # The stored normal carries lambda's sign: dark bars > 0 (row component >= 0).
    assert np.all(chains.gradient[:, 0] > 0) == dark


@pytest.mark.parametrize("dark", [True, False])
def test_refinement_brings_a_centre_point_back_onto_the_bar(dark):
    image, a, b = _slanted_bar(2.0, dark)
    smooth = cv2.GaussianBlur(image, (0, 0), 1.0)
    chains = trace_edge_chains(detect_ridges(image, **_THRESHOLDS), min_points=20)
    start = chains.points_px + np.array([0.8, 0.0])
    refined = refine_ridge_centre(smooth, start, chains.gradient, half_width_px=3)
    error = refined[:, 0] - (a + b * refined[:, 1])
    assert np.abs(error).max() < 0.15


def test_a_sharpened_step_gives_no_bar_beside_it():
    """Unsharp masking puts a thin bright and a thin dark band along a step: one-sided
    bands, not bars."""
    cols = np.arange(300, dtype=np.float32)
    step = np.where(cols < 150.4, 60.0, 200.0).astype(np.float32)
    image = np.tile(cv2.GaussianBlur(step[None, :], (0, 0), 0.8), (200, 1))
    blurred = cv2.GaussianBlur(image, (0, 0), 1.5)
    sharpened = np.clip(image + 1.0 * (image - blurred), 0, 255).astype(np.float32)
    chains = trace_edge_chains(detect_ridges(sharpened, **_THRESHOLDS), min_points=20)
    assert chains.n_chains == 0
    # The same halo strength around a real bar leaves the bar.
    bar, _, _ = _slanted_bar(2.0, True)
    sharpened_bar = bar + 1.0 * (bar - cv2.GaussianBlur(bar, (0, 0), 1.5))
    assert trace_edge_chains(detect_ridges(sharpened_bar, **_THRESHOLDS),
                             min_points=20).n_chains == 1


def _thin_line_scene(k1: float, k2: float, *, seed: int, width: int = 1200,
                     height: int = 900) -> np.ndarray:
    """Only faint thin lines (2.5 px, contrast 30): cables and joints across the
    frame, too weak for Canny on the reduced (half-size) detection image."""
    rng = np.random.default_rng(seed)
    supersample, margin = 2, 0.3
    shape = (round(height * (1 + 2 * margin)) * supersample,
             round(width * (1 + 2 * margin)) * supersample)
    canvas = np.full(shape, 150.0, np.float32)
    thickness = round(2.5 * supersample)
    for _ in range(14):
        # Lines across the frame at random angles and offsets.
        angle = rng.uniform(0, math.pi)
        centre = np.array([rng.uniform(0.3, 0.7) * shape[1], rng.uniform(0.3, 0.7) * shape[0]])
        direction = np.array([math.cos(angle), math.sin(angle)]) * max(shape)
        p, q = (centre - direction).astype(int), (centre + direction).astype(int)
        cv2.line(canvas, tuple(int(v) for v in p), tuple(int(v) for v in q), 120.0,
                 thickness, cv2.LINE_AA)
    cols = (np.arange(width * supersample) + 0.5) / supersample - 0.5
    rows = (np.arange(height * supersample) + 0.5) / supersample - 0.5
    col_grid, row_grid = np.meshgrid(cols, rows)
    cx, cy = (width - 1) / 2, (height - 1) / 2
    r2 = ((col_grid - cx) ** 2 + (row_grid - cy) ** 2) / (math.hypot(width, height) / 2) ** 2
    factor = 1 + k1 * r2 + k2 * r2 * r2
    map_x = ((cx + (col_grid - cx) * factor + margin * width + 0.5) * supersample - 0.5)
    map_y = ((cy + (row_grid - cy) * factor + margin * height + 0.5) * supersample - 0.5)
    fine = cv2.remap(canvas, map_x.astype(np.float32), map_y.astype(np.float32),
                     cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    image = cv2.resize(fine, (width, height), interpolation=cv2.INTER_AREA)
    image += rng.normal(0.0, 1.5, image.shape).astype(np.float32)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def test_faint_thin_lines_are_measured_with_ridges_and_not_without():
    k1, k2 = 0.05, -0.01
    image = _thin_line_scene(k1, k2, seed=5)
    without = estimate_distortion(image)
    assert not without
    with_ridges = estimate_distortion(image, ridge_lines=True)
    assert with_ridges, with_ridges
    error, _ = worst_radius_displacement(with_ridges.k1 - k1, with_ridges.k2 - k2)
    error_px = error * math.hypot(*image.shape) / 2
    assert error_px < max(1.0, 3 * with_ridges.worst_radius_std_px)


def test_ridge_thresholds_are_validated():
    image = np.full((100, 100), 128, np.uint8)
    with pytest.raises(AnalysisError) as raised:
        estimate_distortion(image, ridge_lines=True, ridge_low=10.0, ridge_high=5.0)
    assert raised.value.code == "bad_parameter"
    with pytest.raises(AnalysisError):
        estimate_distortion(image, ridge_low=-1.0)
