import numpy as np
import pytest

from lensprint.plugin.registry.features import (
    FeatureGroup,
    ImageMeasurement,
    best_pattern,
    build_feature_table,
    scorable_patterns,
)

NAMES = ("a", "b", "c")


def _measurements():
    return [
        ImageMeasurement(k1=0.05, k2=-0.01, focal_length_mm=7.8, kharrazi={"a": 1, "b": 2, "c": 3}),
        ImageMeasurement(focal_length_mm=7.8, kharrazi={"a": 4, "b": 5, "c": 6}),
        ImageMeasurement(k1=0.02, k2=0.0, kharrazi={"a": 7, "b": 8}),
    ]


def test_all_with_zoom_columns_and_missing_groups_stay_nan():
    table = build_feature_table(_measurements(), "all", NAMES, zoom_profiles=True)
    assert table.columns == ("displacement_r1", "displacement_r0.5", "focal_length_mm",
                             "a", "b", "c")
    # k1 r^2 + k2 r^4 at r = 1 and 1/2; names outside the Kharrazi scheme stay linear.
    np.testing.assert_allclose(table.values[0], [0.04, 0.05 / 4 - 0.01 / 16, 7.8, 1, 2, 3])
    assert np.isnan(table.values[1, :2]).all()
    assert table.pattern_of(0) == frozenset(FeatureGroup)
    assert table.pattern_of(1) == {FeatureGroup.FOCAL, FeatureGroup.KHARRAZI}
    # A partly missing Kharrazi vector marks the whole group absent.
    assert table.pattern_of(2) == {FeatureGroup.DISTORTION}


def test_distortion_set_without_zoom_has_two_columns():
    table = build_feature_table(_measurements(), "distortion")
    assert table.columns == ("displacement_r1", "displacement_r0.5")
    assert table.available()[:, 0].tolist() == [True, False, True]


def test_kharrazi_names_required():
    with pytest.raises(ValueError, match="kharrazi_names"):
        build_feature_table(_measurements(), "kharrazi")


def test_fallback_patterns_never_focal_alone():
    groups = (FeatureGroup.DISTORTION, FeatureGroup.FOCAL, FeatureGroup.KHARRAZI)
    patterns = scorable_patterns(groups)
    assert patterns[0] == frozenset(groups)
    assert frozenset({FeatureGroup.KHARRAZI}) in patterns
    assert all(p != {FeatureGroup.FOCAL} for p in patterns)
    assert best_pattern(frozenset({FeatureGroup.FOCAL, FeatureGroup.KHARRAZI}), patterns) == {
        FeatureGroup.KHARRAZI
    }
    distortion_only = scorable_patterns((FeatureGroup.DISTORTION,))
    assert best_pattern(frozenset({FeatureGroup.KHARRAZI}), distortion_only) is None


def test_distortion_reliability_travels_with_the_rows():
    measurements = [
        ImageMeasurement(k1=0.05, k2=-0.01, k1_std=0.004, k2_std=0.006, k1_k2_correlation=-0.95,
                         covered_radius=0.95),
        ImageMeasurement(k1=0.05, k2=-0.01, k1_std=0.04, k2_std=0.06, k1_k2_correlation=-0.95,
                         covered_radius=0.62),
        ImageMeasurement(kharrazi=None),
        ImageMeasurement(k1=0.05, k2=-0.01),  # no stated uncertainty
    ]
    table = build_feature_table(measurements, "distortion")
    assert table.column_std.shape == table.values.shape
    # The photo with the shorter lines and larger stated std is the less reliable one.
    assert table.covered_displacement_std[1] > table.covered_displacement_std[0] > 0
    assert (table.column_std[1] > table.column_std[0]).all()
    assert np.isnan(table.covered_displacement_std[2]) and np.isnan(table.column_std[2]).all()
    assert np.isnan(table.covered_displacement_std[3])
    assert table.column_std[3].tolist() == [0.0, 0.0]
    subset = table.rows([1, 3])
    assert subset.covered_displacement_std[0] == table.covered_displacement_std[1]
    np.testing.assert_array_equal(subset.column_std, table.column_std[[1, 3]])
