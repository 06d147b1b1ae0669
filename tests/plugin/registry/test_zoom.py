import numpy as np
import pytest

from lensprint.plugin.registry.zoom import (
    FOCAL_ROUNDING_TOLERANCE_MM,
    MIN_REFERENCES_PER_INTERVAL,
    RANGE_FROM_ENROLLMENT,
    RANGE_FROM_LENSFUN,
    ZoomRange,
    distortion_stats_by_interval,
    interval_profiles,
)
from lensprint.worker.analysis.lensfun_model import fixed_lens_focal_range_mm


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


def test_a_zoom_lens_lensfun_knows_is_split_over_its_real_range():
    # Canon PowerShot A80: lensfun's lens is 7.813-23.406 mm; references only reach 15 mm.
    lens = fixed_lens_focal_range_mm("Canon", "Canon PowerShot A80")
    assert lens == pytest.approx((7.813, 23.406), abs=1e-3)
    zoom = ZoomRange.for_camera([7.8, 7.8, 11.0, 15.0], lens)
    assert zoom.source == RANGE_FROM_LENSFUN and zoom.n_intervals == 5
    assert zoom.min_focal_mm == pytest.approx(7.8) and zoom.max_focal_mm == pytest.approx(23.406)
    # A tele shot the references never reached still has its interval.
    assert zoom.interval_of(23.0) == 5


def test_a_zoom_enrolled_at_one_position_has_one_interval_even_when_lensfun_knows_it():
    # Nikon E4200 (lensfun: 7.8-23.4 mm) photographed at the wide end only, EXIF jitter.
    lens = fixed_lens_focal_range_mm("NIKON", "E4200")
    assert lens is not None and lens[1] > 3 * lens[0] - 1
    zoom = ZoomRange.for_camera([7.816, 7.84, 7.856], lens)
    assert zoom.n_intervals == 1 and zoom.source == RANGE_FROM_ENROLLMENT
    assert zoom.interval_of(7.85) == 1 and zoom.interval_of(20.0) is None


def test_a_fixed_lens_lensfun_knows_has_one_interval_from_lensfun():
    lens = fixed_lens_focal_range_mm("RICOH IMAGING COMPANY, LTD.", "RICOH GR")
    assert lens == pytest.approx((5.9, 5.9), abs=1e-3)
    zoom = ZoomRange.for_camera([5.9, 5.9], lens)
    assert zoom.n_intervals == 1 and zoom.source == RANGE_FROM_LENSFUN


def test_a_camera_lensfun_does_not_know_keeps_the_enrollment_range():
    # Panasonic DMC-LC80 is not in lensfun's database (nor is the Galaxy S20).
    assert fixed_lens_focal_range_mm("Panasonic", "DMC-LC80") is None
    assert fixed_lens_focal_range_mm("samsung", "SM-G980F") is None
    zoom = ZoomRange.for_camera([5.8, 9.0, 17.4], fixed_lens_focal_range_mm("Panasonic",
                                                                              "DMC-LC80"))
    assert zoom.source == RANGE_FROM_ENROLLMENT and zoom.n_intervals == 5
    assert (zoom.min_focal_mm, zoom.max_focal_mm) == (5.8, 17.4)
    assert ZoomRange.for_camera([None], None) is None


def test_references_outside_the_lensfun_lens_keep_the_enrollment_range():
    # 30-60 mm is no A80 lens: lensfun's match is not this camera's lens.
    zoom = ZoomRange.for_camera([30.0, 45.0, 60.0], (7.813, 23.406))
    assert zoom.source == RANGE_FROM_ENROLLMENT and zoom.min_focal_mm == 30.0
    # A focal a hair outside (EXIF rounding) still uses lensfun, extended to cover it.
    near = ZoomRange.for_camera([7.78, 15.0], (7.813, 23.406))
    assert near.source == RANGE_FROM_LENSFUN and near.min_focal_mm == 7.78


def _camera_shots(rng, per_interval):
    """Focal lengths and k of references spread over an A80's five intervals."""
    centres = [8.5, 11.6, 14.7, 17.8, 20.9]
    focal, k1, k2 = [], [], []
    for centre, n in zip(centres, per_interval, strict=True):
        for _ in range(n):
            focal.append(centre)
            k1.append(float(rng.normal(0.05 - 0.002 * centre, 0.002)))
            k2.append(float(rng.normal(-0.01, 0.001)))
    return focal, k1, k2


def test_sparse_intervals_fall_back_to_the_pooled_profile_and_say_so():
    rng = np.random.default_rng(17)
    focal, k1, k2 = _camera_shots(rng, [6, 2, 0, 3, 1])
    focal.append(12.0)  # a reference in interval 2 whose k was not measured
    k1.append(None)
    k2.append(None)
    zoom = ZoomRange.for_camera(focal, (7.813, 23.406))
    profiles = interval_profiles(zoom, focal, k1, k2)
    assert [p.interval for p in profiles] == [1, 2, 3, 4, 5]
    assert [p.n_images for p in profiles] == [6, 3, 0, 3, 1]
    assert [p.n_measured for p in profiles] == [6, 2, 0, 3, 1]
    assert [p.pooled for p in profiles] == [False, True, True, False, True]
    measured = [(a, b) for a, b in zip(k1, k2, strict=True) if a is not None]
    pooled = profiles[2].stats
    assert pooled.count == len(measured) == 12
    assert pooled.mean_k1 == pytest.approx(np.mean([a for a, _ in measured]))
    assert np.asarray(pooled.covariance) == pytest.approx(np.cov(np.array(measured),
                                                                 rowvar=False))
    assert profiles[0].stats.count == 6 and profiles[0].pooled_reason is None
    reason = profiles[1].pooled_reason
    assert "2 reference(s) with measured k" in reason and "pooled" in reason
    assert f"fewer than {MIN_REFERENCES_PER_INTERVAL}" in reason


def test_one_interval_is_its_own_pool_and_no_measured_k_gives_no_statistics():
    single = interval_profiles(ZoomRange.for_camera([5.4, 5.4], None), [5.4, 5.4],
                               [0.01, 0.02], [0.0, 0.001])
    assert len(single) == 1 and not single[0].pooled and single[0].stats.count == 2
    unmeasured = interval_profiles(ZoomRange(7.8, 23.4, 5), [7.8, 20.0], [None, None],
                                   [None, None])
    assert all(p.stats is None and not p.pooled for p in unmeasured)
