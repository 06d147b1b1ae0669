import numpy as np

from lensprint.plugin.registry.distortion_novelty import (
    curve_p_values,
    fit_curve_novelty,
    reference_scale,
)
from lensprint.plugin.registry.features import ImageMeasurement, build_feature_table

LENSES = {"cam0": (0.05, -0.01), "cam1": (0.10, -0.04), "cam2": (0.03, 0.005)}


def _photos(rng, lens, n, spread=0.002, stated=(0.001, 0.01), covered=0.9):
    """Photos of one lens: shot-to-shot spread beyond the stated error, and a
    stated error (k1 std) drawn per photo from the range `stated`."""
    out = []
    for _ in range(n):
        s1 = rng.uniform(*stated)
        s2 = 1.5 * s1
        k = np.asarray(lens) + rng.normal(scale=spread, size=2) + rng.normal(size=2) * (s1, s2)
        out.append(ImageMeasurement(k1=float(k[0]), k2=float(k[1]), k1_std=s1, k2_std=s2,
                                    covered_radius=covered))
    return out


def _fit(rng, n_refs=8):
    refs, labels = [], []
    for camera, lens in LENSES.items():
        refs += _photos(rng, lens, n_refs)
        labels += [camera] * n_refs
    table = build_feature_table(refs, "distortion")
    return fit_curve_novelty(table, np.asarray(labels), "distortion", 3, 10.0)


def test_known_photos_are_rejected_about_alpha_and_strangers_mostly():
    rng = np.random.default_rng(7)
    test = _fit(rng)
    known = build_feature_table(_photos(rng, LENSES["cam0"], 400), "distortion")
    p_known = test.p_values(known.values, ["cam0"] * 400, known)
    assert 0.0 < np.mean(p_known <= 0.05) <= 0.1
    stranger = build_feature_table(_photos(rng, (0.07, -0.01), 100, stated=(0.001, 0.002)),
                                   "distortion")
    p_stranger = test.p_values(stranger.values, ["cam0"] * 100, stranger)
    assert np.mean(p_stranger <= 0.05) >= 0.9


def test_a_photo_is_judged_by_its_own_stated_uncertainty():
    # The same offset from cam0's lens: rejected when the photo states a small
    # error, accepted when its lines measured k too poorly to tell.
    test = _fit(np.random.default_rng(3))
    offset = np.asarray(LENSES["cam0"]) + (0.02, 0.0)
    precise = ImageMeasurement(k1=offset[0], k2=offset[1], k1_std=0.001, k2_std=0.0015,
                               covered_radius=0.9)
    vague = ImageMeasurement(k1=offset[0], k2=offset[1], k1_std=0.05, k2_std=0.075,
                             covered_radius=0.9)
    table = build_feature_table([precise, vague], "distortion")
    p = test.p_values(table.values, ["cam0", "cam0"], table)
    assert p[0] < 0.01 < 0.5 < p[1]


def test_untested_rows_and_cameras_give_nan():
    rng = np.random.default_rng(1)
    test = _fit(rng)
    rows = [ImageMeasurement(k1=None, k2=None)] + _photos(rng, LENSES["cam1"], 1)
    table = build_feature_table(rows, "distortion")
    p = test.p_values(table.values, ["cam0", "not enrolled"], table)
    assert np.isnan(p).all()
    assert np.isnan(test.p_values(table.values, ["cam1", "cam1"])).all()  # no table


def test_too_few_measured_references_fit_nothing():
    rng = np.random.default_rng(2)
    refs = _photos(rng, LENSES["cam0"], 5) + _photos(rng, LENSES["cam1"], 2)
    table = build_feature_table(refs, "distortion")
    assert fit_curve_novelty(table, np.asarray(["cam0"] * 5 + ["cam1"] * 2),
                             "distortion", 3, 10.0) is None


def test_scale_widens_never_narrows():
    assert reference_scale(np.array([0.1, 0.2])) == 1.0
    assert reference_scale(np.array([2.0, 2.0])) == 2.0
    assert curve_p_values(np.array([0.0, 2.0]), 1.0)[1] == np.exp(-2.0)
    assert np.isnan(curve_p_values(np.array([np.nan]))).all()
