import numpy as np

from lensprint.plugin.registry.stabilise import (
    kharrazi_column_name,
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
