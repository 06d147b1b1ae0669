"""Tests of the radial-distortion estimator on seeded synthetic renders and a real photo.

The renders draw straight-edged shapes anti-aliased at 2x supersampling in the ideal
(undistorted) scene, then distort by remapping: the output pixel at distorted radius
r_d samples the scene at r_u = r_d + k1 r_d^3 + k2 r_d^5 (SPEC section 1), and add
blur, noise and JPEG compression.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from shared_data import needs_shared, shared_path

from lensprint.worker.analysis.distortion import (
    DISTORTION_VERSION,
    DistortionEstimate,
    DistortionParams,
    FailedEstimate,
    estimate_distortion,
    worst_radius_displacement,
)
from lensprint.worker.analysis.errors import AnalysisError

_SUPERSAMPLE = 2
_MARGIN = 0.35  # ideal canvas extends this fraction of the size beyond each border
_SHIFT = 4  # cv2 drawing: coordinates carry 4 fractional bits

SPEC_KEYS = {"status", "k1", "k2", "k1_std", "k2_std", "n_lines", "residual_px"}


def _polygon(canvas: np.ndarray, corners_px: np.ndarray, value: int) -> None:
    """Fill a polygon given in output-pixel coordinates (x = column, y = row)."""
    n_rows, n_cols = canvas.shape
    margin = np.array([_MARGIN * n_cols, _MARGIN * n_rows]) / (_SUPERSAMPLE * (1 + 2 * _MARGIN))
    canvas_xy = ((corners_px + margin + 0.5) * _SUPERSAMPLE - 0.5) * (1 << _SHIFT)
    cv2.fillPoly(canvas, [np.rint(canvas_xy).astype(np.int32)], int(value),
                 lineType=cv2.LINE_AA, shift=_SHIFT)


def _ideal_scene(width: int, height: int, scene: str, rng: np.random.Generator) -> np.ndarray:
    """Ideal (undistorted) scene at supersampled resolution, with margins."""
    canvas_shape = (round(height * (1 + 2 * _MARGIN)) * _SUPERSAMPLE,
                    round(width * (1 + 2 * _MARGIN)) * _SUPERSAMPLE)
    canvas = np.full(canvas_shape, int(rng.integers(90, 140)), dtype=np.uint8)
    if scene == "blank":
        return canvas
    if scene == "facade":
        # Cornices and pilasters spanning the frame, a window grid, random bars.
        for _ in range(3):
            top = rng.uniform(-0.1, 1.0) * height
            corners = np.array([[-0.3 * width, top], [1.3 * width, top],
                                [1.3 * width, top + rng.uniform(0.02, 0.05) * height],
                                [-0.3 * width, top + rng.uniform(0.02, 0.05) * height]])
            _polygon(canvas, corners, int(rng.integers(0, 256)))
        for _ in range(2):
            left = rng.uniform(-0.1, 1.0) * width
            corners = np.array([[left, -0.3 * height], [left, 1.3 * height],
                                [left + rng.uniform(0.02, 0.05) * width, 1.3 * height],
                                [left + rng.uniform(0.02, 0.05) * width, -0.3 * height]])
            _polygon(canvas, corners, int(rng.integers(0, 256)))
        n_cols, n_rows = int(rng.integers(5, 8)), int(rng.integers(4, 7))
        cell_w = width * 1.3 / n_cols
        cell_h = height * 1.3 / n_rows
        for i in range(n_rows):
            for j in range(n_cols):
                left = -0.15 * width + j * cell_w + rng.uniform(0.1, 0.2) * cell_w
                top = -0.15 * height + i * cell_h + rng.uniform(0.1, 0.2) * cell_h
                w = cell_w * rng.uniform(0.5, 0.7)
                h = cell_h * rng.uniform(0.5, 0.7)
                corners = np.array([[left, top], [left + w, top],
                                    [left + w, top + h], [left, top + h]])
                _polygon(canvas, corners, int(rng.choice([int(rng.integers(10, 60)),
                                                           int(rng.integers(190, 245))])))
        for _ in range(4):
            angle = rng.uniform(0, math.pi)
            centre = rng.uniform([0.2 * width, 0.2 * height], [0.8 * width, 0.8 * height])
            d = np.array([math.cos(angle), math.sin(angle)]) * 2 * width
            n = np.array([-d[1], d[0]]) / np.hypot(*d) * rng.uniform(6, 14)
            corners = np.array([centre - d - n, centre + d - n, centre + d + n,
                                centre - d + n])
            _polygon(canvas, corners, int(rng.integers(0, 256)))
        return canvas
    if scene == "central":
        # Rectangles only within a radius of about 0.3 half-diagonals.
        half = 0.3 * math.hypot(width, height) / 2 / math.sqrt(2)
        cx, cy = (width - 1) / 2, (height - 1) / 2
        for _ in range(6):
            w, h = rng.uniform(0.3, 1.0, size=2) * half
            left = cx + rng.uniform(-half, half - w)
            top = cy + rng.uniform(-half, half - h)
            corners = np.array([[left, top], [left + w, top], [left + w, top + h],
                                [left, top + h]])
            _polygon(canvas, corners, int(rng.integers(0, 256)))
        return canvas
    if scene == "discs":
        for _ in range(25):
            centre = rng.uniform([0, 0], [width, height]) * _SUPERSAMPLE
            centre += np.array([_MARGIN * width, _MARGIN * height]) * _SUPERSAMPLE
            radius = rng.uniform(0.03, 0.2) * width * _SUPERSAMPLE
            cv2.circle(canvas, tuple(int(v) for v in centre), int(radius),
                       int(rng.integers(0, 256)), -1, lineType=cv2.LINE_AA)
        return canvas
    raise ValueError(scene)


def render(
    k1: float, k2: float, *, seed: int, width: int = 400, height: int = 300,
    scene: str = "facade", noise_std: float = 2.0, jpeg_quality: int = 92,
) -> np.ndarray:
    """A distorted grey image of ``scene`` with the given SPEC-convention k1, k2."""
    rng = np.random.default_rng(seed)
    canvas = _ideal_scene(width, height, scene, rng)
    # Output sample positions at 2x, in output-pixel coordinates.
    cols = (np.arange(width * _SUPERSAMPLE) + 0.5) / _SUPERSAMPLE - 0.5
    rows = (np.arange(height * _SUPERSAMPLE) + 0.5) / _SUPERSAMPLE - 0.5
    col_grid, row_grid = np.meshgrid(cols, rows)
    cx, cy = (width - 1) / 2, (height - 1) / 2
    half_diagonal = math.hypot(width, height) / 2
    r2 = ((col_grid - cx) ** 2 + (row_grid - cy) ** 2) / half_diagonal**2
    factor = 1 + k1 * r2 + k2 * r2 * r2
    col_u = cx + (col_grid - cx) * factor
    row_u = cy + (row_grid - cy) * factor
    map_x = ((col_u + _MARGIN * width + 0.5) * _SUPERSAMPLE - 0.5).astype(np.float32)
    map_y = ((row_u + _MARGIN * height + 0.5) * _SUPERSAMPLE - 0.5).astype(np.float32)
    fine = cv2.remap(canvas.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)
    image = cv2.resize(fine, (width, height), interpolation=cv2.INTER_AREA)
    image = cv2.GaussianBlur(image, (0, 0), 0.6)
    image += rng.normal(0.0, noise_std, image.shape).astype(np.float32)
    image = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    ok, encoded = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
    assert ok
    return cv2.imdecode(encoded, cv2.IMREAD_GRAYSCALE)


def worst_error_px(estimate, k1: float, k2: float, width: int, height: int) -> float:
    error, _ = worst_radius_displacement(estimate.k1 - k1, estimate.k2 - k2)
    return error * math.hypot(width, height) / 2


# Known-answer cases (SPEC convention); "mustache": barrel at the centre turning to
# pincushion near the corners (displacement k1 r^3 + k2 r^5 changes sign at r ~ 0.8).
KNOWN_CASES = {
    "barrel": (0.06, -0.012),
    "pincushion": (-0.045, 0.008),
    "mustache": (0.05, -0.08),
    "none": (0.0, 0.0),
}


@pytest.mark.parametrize("case", sorted(KNOWN_CASES))
def test_recovers_known_distortion(case):
    k1, k2 = KNOWN_CASES[case]
    width, height = 800, 600
    image = render(k1, k2, seed=sorted(KNOWN_CASES).index(case) + 10, width=width,
                   height=height)
    estimate = estimate_distortion(image)
    assert isinstance(estimate, DistortionEstimate) and estimate
    error_px = worst_error_px(estimate, k1, k2, width, height)
    # About 0.2 px is typical at this size; 1 px would be a broken estimator.
    assert error_px < 1.0, (case, estimate)
    # The stated uncertainty must cover the truth.
    assert error_px < 3.0 * estimate.worst_radius_std_px + 0.1
    assert estimate.support.n_lines >= 6
    assert estimate.support.max_radius > 0.8
    assert estimate.residual_px < 0.3


def test_large_photo_detected_at_a_larger_reduction_keeps_its_lines_and_accuracy():
    """A photo over ``detection_max_side_px`` is reduced more (here 4 times): the
    pieces it keeps are as long in pixels, so it finds the same lines as at the
    usual 2 times, and the full-resolution refinement keeps the accuracy."""
    k1, k2 = KNOWN_CASES["barrel"]
    width, height = 1600, 1200
    image = render(k1, k2, seed=21, width=width, height=height)
    at_four = estimate_distortion(image, detection_max_side_px=400)
    at_two = estimate_distortion(image)
    assert at_four and at_two
    assert at_four.support.n_lines >= 0.8 * at_two.support.n_lines
    assert worst_error_px(at_four, k1, k2, width, height) < 1.0
    assert worst_error_px(at_two, k1, k2, width, height) < 1.0


def test_detection_reduction_follows_the_image_size():
    settings = DistortionParams()
    assert settings.detection_factor(3024, 4032) == 4
    assert settings.detection_factor(1704, 2272) == 2
    assert settings.detection_factor(480, 640) == 2  # never less than detection_downsample


def test_barrel_sign_convention():
    estimate = estimate_distortion(render(0.08, 0.0, seed=3, width=800, height=600))
    assert estimate.k1 + estimate.k2 > 0.05


def test_rescaled_photo_gives_same_coefficients():
    big = render(0.05, -0.01, seed=0, width=800, height=600)
    small = cv2.resize(big, (400, 300), interpolation=cv2.INTER_AREA)
    at_full, at_half = estimate_distortion(big), estimate_distortion(small)
    assert at_full and at_half
    difference, _ = worst_radius_displacement(at_full.k1 - at_half.k1,
                                              at_full.k2 - at_half.k2)
    combined_std = math.hypot(at_full.worst_radius_std_px / 500.0,
                              at_half.worst_radius_std_px / 250.0)
    assert difference < 3.0 * combined_std + 0.001
    assert difference < 0.005  # half-diagonals: 1.25 px at 400x300


@pytest.mark.parametrize("scene", ["blank", "central", "discs"])
def test_no_usable_lines_is_insufficient_not_zero(scene):
    estimate = estimate_distortion(render(0.05, -0.01, seed=1, scene=scene))
    assert isinstance(estimate, FailedEstimate)
    assert not estimate
    assert estimate.status == "insufficient_lines"
    assert estimate.k1 is None and estimate.k2 is None
    assert estimate.reason


def test_json_has_spec_keys():
    good = estimate_distortion(render(0.05, -0.01, seed=2))
    bad = estimate_distortion(np.full((300, 400), 128, np.uint8))
    for estimate in (good, bad):
        record = estimate.to_json()
        assert set(record) >= SPEC_KEYS
        assert record["version"] == DISTORTION_VERSION
    assert good.to_json()["status"] == "ok"
    assert isinstance(good.to_json()["k1"], float)
    assert bad.to_json()["k1"] is None and bad.to_json()["residual_px"] is None
    assert bad.to_json()["reason"]


def test_uncertainty_is_split_into_covered_radius_and_extrapolated_corner():
    """The covered-radius std never exceeds the worst over [0, 1]; the corner value is
    k1 + k2 in pixels, flagged as extrapolated when no line reaches the corner."""
    image = render(0.05, -0.01, seed=2)
    estimate = estimate_distortion(image)
    assert estimate
    half_diagonal = math.hypot(*image.shape) / 2.0
    record = estimate.to_json()
    assert 0 < record["covered_radius_std_px"] <= record["worst_radius_std_px"]
    assert record["corner_displacement_px"] == pytest.approx(
        (estimate.k1 + estimate.k2) * half_diagonal)
    assert record["corner_displacement_std_px"] > 0
    assert record["corner_extrapolated"] is (record["max_radius"] < 0.95)
    # Without the jackknifes (by line and by sector) the (cluster-robust) uncertainty
    # can only be smaller at r = 0.75, where the larger covariance is chosen.
    plain = estimate_distortion(image, jackknife_covariance=False)
    assert _std_at(plain, 0.75) <= _std_at(estimate, 0.75) + 1e-12
    bad = estimate_distortion(np.full((300, 400), 128, np.uint8)).to_json()
    assert bad["corner_displacement_px"] is None and bad["corner_extrapolated"] is None


def _std_at(estimate, radius: float) -> float:
    """One-sigma of the displacement k1 r^3 + k2 r^5 (half-diagonals) at ``radius``."""
    a, b = estimate.k1_std * radius**3, estimate.k2_std * radius**5
    return math.sqrt(a * a + b * b + 2.0 * estimate.k1_k2_correlation * a * b)


def test_float_input_matches_uint8():
    image = render(0.05, -0.01, seed=4)
    as_uint8 = estimate_distortion(image)
    as_float = estimate_distortion(image.astype(np.float64) / 255.0)
    assert as_float.k1 == pytest.approx(as_uint8.k1, abs=1e-6)


@pytest.mark.parametrize(
    ("gray", "params", "named"),
    [
        (np.zeros((300, 400, 3), np.uint8), {}, "gray"),
        (np.zeros((30, 400), np.uint8), {}, "gray"),
        (np.full((300, 400), 2.0), {}, "gray"),
        (np.full((300, 400), np.nan), {}, "gray"),
        (np.zeros((300, 400), np.int32), {}, "gray"),
        (np.zeros((300, 400), np.uint8), {"min_lines": 0}, "min_lines"),
        (np.zeros((300, 400), np.uint8), {"canny_low": -1.0}, "canny_low"),
        (np.zeros((300, 400), np.uint8), {"min_lenght_fraction": 0.1}, "min_lenght_fraction"),
        (np.zeros((300, 400), np.uint8), {"noise_bias_correction": True},
         "noise_bias_correction"),
    ],
)
def test_bad_input_raises_naming_the_parameter(gray, params, named):
    with pytest.raises(AnalysisError, match=named):
        estimate_distortion(gray, **params)


_LUND = shared_path("corpus", "opensfm", "lund")


@needs_shared("corpus", "opensfm", "lund")
def test_real_street_photo_runs_end_to_end():
    gray = cv2.imread(str(_LUND / "images" / "01.jpg"), cv2.IMREAD_GRAYSCALE)
    assert gray is not None
    estimate = estimate_distortion(gray)
    assert estimate.status in {"ok", "insufficient_lines"}
    if estimate:
        assert math.isfinite(estimate.k1) and math.isfinite(estimate.k2)
        assert estimate.k1_std > 0 and estimate.k2_std > 0
        assert estimate.support.n_lines >= 6
