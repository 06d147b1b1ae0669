import numpy as np
import pytest

from lensprint.plugin.registry.stabilise import (
    LENS_PRIOR_COVARIANCE,
    LENS_PRIOR_MEAN,
    covered_displacement_std,
    displacement_coordinates,
    kharrazi_column_name,
    measurement_covariance,
    posterior_k,
    relative_displacements,
    stabilised_kharrazi,
)
from lensprint.worker.analysis.kharrazi import FEATURE_NAMES, compute_kharrazi


def test_every_worker_feature_has_its_intended_transform():
    kinds = [kharrazi_column_name(n).split(" ")[0] if " " in kharrazi_column_name(n)
             else "linear" for n in FEATURE_NAMES]
    # 3 means + 3 neighbour centroids linear; 3 channel correlations Fisher z; the
    # normalised cross-correlation log(1 - r); the other 24 (ratios, wavelet and
    # IQM magnitudes) logarithms.
    assert kinds.count("linear") == 6
    assert kinds.count("atanh") == 3
    assert kinds.count("log1m") == 1
    assert kinds.count("log") == 24
    assert kharrazi_column_name("red_green_correlation") == "atanh red_green_correlation"


def test_transforms_are_exact_and_monotonic():
    names = ("green_blue_energy_ratio", "red_blue_correlation",
             "iqm_normalised_cross_correlation", "red_mean_level")
    low = stabilised_kharrazi(dict(zip(names, (0.5, 0.3, 0.999, 100.0), strict=True)), names)
    high = stabilised_kharrazi(dict(zip(names, (2.0, 0.6, 0.9999, 101.0), strict=True)), names)
    np.testing.assert_allclose(low, [np.log(0.5), np.arctanh(0.3), np.log(0.001), 100.0])
    # log(1 - r) falls as r rises; the others rise with their feature.
    assert [h > lo for h, lo in zip(high, low, strict=True)] == [True, True, False, True]


def test_constant_image_gives_finite_coordinates():
    # A constant image: zero errors, documented correlations, NCC exactly 1.
    features = compute_kharrazi(np.full((64, 64, 3), 128, np.uint8)).to_json()
    coordinates = stabilised_kharrazi(features, FEATURE_NAMES)
    assert np.isfinite(coordinates).all()


def test_missing_feature_is_nan():
    assert np.isnan(stabilised_kharrazi({}, ("iqm_mean_square_error_level2",))[0])


def test_relative_displacement_follows_spec_model():
    # Delta r / r = k1 r^2 + k2 r^4 (SPEC section 1) at r = 1 and r = 1/2.
    assert relative_displacements(0.0483, -0.0100) == (0.0383, 0.0483 / 4 - 0.0100 / 16)


def test_a_precise_measurement_keeps_its_displacements():
    covariance = measurement_covariance(1e-5, 1e-5, -0.9)
    values, stds = displacement_coordinates(0.0483, -0.0100, covariance)
    np.testing.assert_allclose(values, relative_displacements(0.0483, -0.0100), atol=1e-6)
    assert max(stds) < 2e-5
    # Without a stated uncertainty (a simulator's true k) nothing moves.
    assert displacement_coordinates(0.0483, -0.0100, None) == (
        relative_displacements(0.0483, -0.0100), (0.0, 0.0))


def test_an_extrapolated_corner_is_drawn_to_real_lenses_where_the_lines_are_kept():
    # A real Canon A10 photo (realdev) whose lines stop at r = 0.62: k1 = -0.091,
    # k2 = 0.263 give 0.17 at the corner where the camera's other photos give ~0.03.
    covariance = measurement_covariance(0.0499, 0.1821, -0.92)
    measured = relative_displacements(-0.0907, 0.2633)
    (corner, middle), (corner_std, middle_std) = displacement_coordinates(
        -0.0907, 0.2633, covariance)
    assert measured[0] == pytest.approx(0.1726)
    assert abs(corner) < 0.5 * measured[0]
    assert abs(middle - measured[1]) < 2 * middle_std
    assert corner_std > 3 * middle_std


def test_posterior_is_gaussian_conditioning():
    covariance = measurement_covariance(0.01, 0.02, -0.8)
    mean, posterior = posterior_k(0.05, -0.01, covariance)
    prior = np.asarray(LENS_PRIOR_COVARIANCE)
    expected = np.linalg.inv(np.linalg.inv(prior) + np.linalg.inv(covariance))
    np.testing.assert_allclose(posterior, expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        mean, expected @ (np.linalg.solve(prior, LENS_PRIOR_MEAN)
                          + np.linalg.solve(covariance, [0.05, -0.01])), rtol=1e-9)


def test_covered_displacement_std_is_the_worst_within_the_lines_reach():
    covariance = measurement_covariance(0.0499, 0.1821, -0.92)
    radii = np.linspace(0, 1, 2001)
    basis = np.column_stack([radii**3, radii**5])
    curve = np.sqrt(np.einsum("ij,jk,ik->i", basis, covariance, basis))
    assert covered_displacement_std(covariance, 0.62) == pytest.approx(
        curve[radii <= 0.62].max(), rel=1e-3)
    assert covered_displacement_std(covariance, None) == pytest.approx(curve.max(), rel=1e-3)
    assert covered_displacement_std(covariance, 0.62) < covered_displacement_std(covariance, 1.0)
    assert np.isnan(covered_displacement_std(None, 0.9))
    # A missing correlation is taken as 0; a missing std states nothing.
    assert measurement_covariance(0.01, 0.02, None)[0, 1] == 0.0
    assert measurement_covariance(None, 0.02, -0.5) is None
