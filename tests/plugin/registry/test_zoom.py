import numpy as np
import pytest

from lensprint.plugin.registry.zoom import (
    FOCAL_ROUNDING_TOLERANCE_MM,
    ZoomRange,
    distortion_stats_by_interval,
)


def test_edges_and_widest_is_interval_one():
    zoom = ZoomRange.from_focal_lengths([7.8, 39.0, 12.0, None], n_intervals=5)
    assert zoom.edges_mm() == pytest.approx([7.8, 14.04, 20.28, 26.52, 32.76, 39.0])
    assert zoom.interval_of(7.8) == 1
    assert zoom.interval_of(14.0) == 1
    assert zoom.interval_of(14.04) == 2
    assert zoom.interval_of(32.76) == 5
    assert zoom.interval_of(39.0) == 5


def test_out_of_range_is_none_and_scored_against_all_intervals():
    zoom = ZoomRange(10.0, 20.0, 5)
    assert zoom.interval_of(10.0 - FOCAL_ROUNDING_TOLERANCE_MM / 2) == 1
    assert zoom.interval_of(20.0 + FOCAL_ROUNDING_TOLERANCE_MM / 2) == 5
    assert zoom.interval_of(9.0) is None
    assert zoom.interval_of(25.0) is None
    assert zoom.interval_of(None) is None
    assert zoom.interval_of(float("nan")) is None
    assert zoom.intervals_to_score(25.0) == (1, 2, 3, 4, 5)
    assert zoom.intervals_to_score(None) == (1, 2, 3, 4, 5)
    assert zoom.intervals_to_score(15.5) == (3,)


def test_single_focal_length_has_one_interval():
    zoom = ZoomRange.from_focal_lengths([5.4, 5.4, 5.4])
    assert zoom.n_intervals == 1
    assert zoom.interval_of(5.4) == 1
    assert zoom.interval_of(6.0) is None
    with pytest.raises(ValueError, match="n_intervals"):
        ZoomRange(5.4, 5.4, 5)


def test_enrollment_at_one_zoom_position_is_one_interval_however_exif_jitters():
    # Real reference shots at the wide end (7.816-7.856 mm) are one zoom position.
    zoom = ZoomRange.from_focal_lengths([7.816, 7.84, 7.856, 7.82])
    assert zoom.n_intervals == 1 and zoom.interval_of(7.85) == 1
    # 29-30 mm (a DSLR zoom barely moved) is narrower than 10 % of 29 mm.
    assert ZoomRange.from_focal_lengths([29.0, 30.0]).n_intervals == 1


def test_a_short_zoom_range_gets_only_intervals_at_least_a_tenth_of_the_focal_wide():
    zoom = ZoomRange.from_focal_lengths([10.0, 12.5], n_intervals=5)
    assert zoom.n_intervals == 2 and zoom.width_mm >= 1.0


def test_no_focal_lengths_gives_no_range():
    assert ZoomRange.from_focal_lengths([None, None]) is None


@pytest.mark.parametrize(("low", "high", "n"), [(0.0, 10.0, 5), (10.0, 5.0, 5), (5.0, 10.0, 0)])
def test_invalid_range_rejected(low, high, n):
    with pytest.raises(ValueError):
        ZoomRange(low, high, n)


def test_distortion_stats_per_interval():
    rng = np.random.default_rng(3)
    wide = rng.normal([0.05, -0.01], [0.002, 0.001], size=(40, 2))
    tele = rng.normal([0.00, 0.002], [0.002, 0.001], size=(30, 2))
    focal = [6.0] * 40 + [30.0] * 30 + [18.0]
    k1 = [*wide[:, 0], *tele[:, 0], None]
    k2 = [*wide[:, 1], *tele[:, 1], None]
    zoom = ZoomRange.from_focal_lengths(focal)
    stats = distortion_stats_by_interval(zoom, focal, k1, k2)
    assert sorted(stats) == [1, 5]
    assert stats[1].count == 40 and stats[5].count == 30
    assert stats[1].mean_k1 == pytest.approx(wide[:, 0].mean())
    assert stats[5].mean_k2 == pytest.approx(tele[:, 1].mean())
    assert np.asarray(stats[1].covariance) == pytest.approx(np.cov(wide, rowvar=False))


def test_distortion_stats_without_zoom_range_pool_into_interval_one():
    stats = distortion_stats_by_interval(None, [None, None], [0.01, 0.03], [0.0, 0.002])
    assert stats[1].count == 2 and stats[1].mean_k1 == pytest.approx(0.02)
    single = distortion_stats_by_interval(None, [None], [0.01], [0.0])
    assert single[1].covariance is None
