import numpy as np
import pytest

from lensprint.plugin.registry.classifier import train_camera_model
from lensprint.plugin.registry.features import ImageMeasurement, build_feature_table
from lensprint.plugin.registry.openset import (
    _mahalanobis,
    _shrunk,
    fit_group_novelty,
    fit_open_set,
    low_confidence,
    tail_p_values,
)
from lensprint.plugin.registry.rejection_evaluation import leave_one_camera_out


def _gaussian_cameras(rng, n_cameras, n_per_camera, n_columns, spread=6.0):
    centres = rng.normal(scale=spread, size=(n_cameras, n_columns))
    values = np.vstack([c + rng.normal(size=(n_per_camera, n_columns)) for c in centres])
    labels = np.repeat([f"cam{i}" for i in range(n_cameras)], n_per_camera)
    return centres, values, labels


def test_tail_p_values_count_references_at_least_as_strange():
    calibration = np.array([1.0, 2.0, 3.0, 4.0])
    p = tail_p_values(np.array([0.5, 3.0, 9.0]), calibration)
    assert p.tolist() == [5 / 5, 3 / 5, 1 / 5]


def test_group_test_false_rejection_near_alpha_and_far_points_rejected():
    rng = np.random.default_rng(3)
    centres, values, labels = _gaussian_cameras(rng, 4, 30, 3)
    test = fit_open_set(values, labels, [("lens", (0, 1, 2), None)], alpha=0.05)
    fresh = np.vstack([c + rng.normal(size=(250, 3)) for c in centres])
    predicted = list(np.repeat([f"cam{i}" for i in range(4)], 250))
    own = test.evaluate(fresh, predicted)
    # Conformal: about alpha of an enrolled camera's new photos are rejected,
    # neither none (a test that cannot fail) nor many.
    assert 0.01 < own.rejected.mean() < 0.10
    far = test.evaluate(centres[0] + 12.0 + rng.normal(size=(40, 3)), ["cam0"] * 40)
    assert far.rejected.all()
    assert all(r.startswith("lens does not fit cam0") for r in far.reason)


def test_two_groups_keep_false_rejection_at_alpha_not_twice():
    rng = np.random.default_rng(5)
    centres, values, labels = _gaussian_cameras(rng, 4, 40, 6)
    groups = [("distortion", (0, 1), None), ("kharrazi", (2, 3, 4, 5), 2)]
    test = fit_open_set(values, labels, groups, alpha=0.05)
    fresh = np.vstack([c + rng.normal(size=(300, 6)) for c in centres])
    predicted = list(np.repeat([f"cam{i}" for i in range(4)], 300))
    rate = test.evaluate(fresh, predicted).rejected.mean()
    assert 0.01 < rate < 0.085


def test_reason_names_the_group_that_does_not_fit():
    rng = np.random.default_rng(9)
    centres, values, labels = _gaussian_cameras(rng, 3, 20, 6)
    groups = [("distortion", (0, 1), None), ("kharrazi", (2, 3, 4, 5), 2)]
    test = fit_open_set(values, labels, groups)
    odd = centres[1] + rng.normal(size=(10, 6)) * 0.3
    odd[:, :2] += 15.0  # the lens is wrong, the statistics fit
    verdict = test.evaluate(odd, ["cam1"] * 10)
    assert verdict.rejected.all()
    assert all(r.startswith("distortion does not fit cam1") for r in verdict.reason)
    assert all(p["kharrazi"] > 0.05 for p in verdict.group_p)


def test_unmeasured_group_is_not_tested():
    rng = np.random.default_rng(1)
    _, values, labels = _gaussian_cameras(rng, 3, 20, 4)
    test = fit_open_set(values, labels, [("distortion", (0, 1), None), ("kharrazi", (2, 3), None)])
    row = values[:1].copy()
    row[0, :2] = np.nan
    verdict = test.evaluate(row, ["cam0"])
    assert set(verdict.group_p[0]) == {"kharrazi"}
    untested = test.evaluate(values[:1], [None])
    assert untested.group_p[0] == {} and np.isnan(untested.p_value[0])


def test_too_few_references_cannot_reject():
    rng = np.random.default_rng(2)
    _, values, labels = _gaussian_cameras(rng, 3, 5, 2)
    test = fit_open_set(values, labels, [("lens", (0, 1), None)])
    assert not test.can_reject  # 15 pooled references: p >= 1/16 > 0.05
    far = test.evaluate(np.full((3, 2), 100.0), ["cam0"] * 3)
    assert not far.rejected.any()
    assert fit_group_novelty(values[:4], labels[:4], "lens", (0, 1)) is None


def test_can_reject_counts_the_references_the_groups_were_tested_on():
    rng = np.random.default_rng(3)
    _, values, labels = _gaussian_cameras(rng, 3, 7, 2)
    test = fit_open_set(values, labels, [("lens", (0, 1), None)])
    assert test.n_references == 21 and test.can_reject  # p can reach 1/22 <= 0.05
    # Unmeasured on 3 rows: 18 tested references, p >= 1/19 > 0.05.
    values[[0, 7, 14]] = np.nan
    sparse = fit_open_set(values, labels, [("lens", (0, 1), None)])
    assert sparse.n_references == 21 and not sparse.can_reject


class _FixedParametric:
    """A parametric group test whose p-value is the row's first column."""

    name = "curve"
    parametric = True
    calibration = np.zeros(0)
    reference_rows = np.zeros(0, dtype=int)

    def p_values(self, values, predicted, table=None):
        return np.asarray(values, dtype=float)[:, 0]


def test_parametric_group_joins_the_conformal_part_by_a_union_bound():
    rng = np.random.default_rng(5)
    _, values, labels = _gaussian_cameras(rng, 3, 10, 3)
    test = fit_open_set(values, labels, [("stats", (1, 2), None)], alpha=0.05,
                        fitted_tests=[_FixedParametric()])
    near = values[:1, :].copy()  # fits its camera on the conformal group
    rows = np.vstack([near] * 3)
    rows[:, 0] = [0.009, 0.011, np.nan]  # curve p: below / above alpha * 0.2; untested
    verdict = test.evaluate(rows, ["cam0"] * 3)
    assert verdict.rejected.tolist() == [True, False, False]
    assert verdict.reason[0].startswith("curve does not fit cam0")
    assert verdict.p_value[0] == pytest.approx(0.009 / 0.2)
    # Alone (the conformal group untested) the parametric group gets all of alpha.
    alone = np.array([[0.04, np.nan, np.nan]])
    assert test.evaluate(alone, ["cam0"]).rejected.all()
    assert test.can_reject and verdict.can_reject.all()


def test_can_reject_per_photo_follows_the_references_of_its_groups():
    rng = np.random.default_rng(2)
    _, values, labels = _gaussian_cameras(rng, 3, 5, 2)
    test = fit_open_set(values, labels, [("lens", (0, 1), None)])
    verdict = test.evaluate(values[:2], ["cam0", None])
    assert verdict.can_reject.tolist() == [False, False]  # 15 references; untested


def test_alpha_validated():
    with pytest.raises(ValueError, match="alpha"):
        fit_open_set(np.zeros((6, 2)), ["a"] * 3 + ["b"] * 3, [("lens", (0, 1), None)], alpha=0)


def test_low_confidence():
    p = np.array([[0.9, 0.1], [0.45, 0.55], [0.3, 0.7]])
    assert low_confidence(p, 0.6).tolist() == [False, True, False]


def test_classifier_rejects_held_out_far_cluster(clusters, kharrazi_names):
    # Kharrazi features only: tested on the leading principal components.
    measurements, labels = clusters(4, 40, seed=21)
    labels = np.asarray(labels)
    table = build_feature_table(measurements, "kharrazi", kharrazi_names)
    enrolled = np.flatnonzero(labels != "camera_3")
    train, own_test = enrolled[::2], enrolled[1::2]
    model = train_camera_model(table.rows(train), labels[train], seed=0)
    assert model.predict(table.rows(own_test)).unknown.mean() < 0.15
    stranger = model.predict(table.rows(np.flatnonzero(labels == "camera_3")))
    assert stranger.unknown.mean() > 0.9
    assert all(r is not None and r.startswith("kharrazi")
               for r, u in zip(stranger.open_set_reason, stranger.unknown, strict=True) if u)


def test_unknown_distortion_far_from_its_predicted_camera():
    rng = np.random.default_rng(8)
    centres = [(0.05, -0.01), (-0.03, 0.004), (0.0, 0.0)]
    measurements, labels = [], []
    for c, (a, b) in enumerate(centres):
        for k1, k2 in rng.normal((a, b), (0.002, 0.001), size=(30, 2)):
            measurements.append(ImageMeasurement(k1=k1, k2=k2))
            labels.append(f"cam{c}")
    table = build_feature_table(measurements, "distortion")
    model = train_camera_model(table, labels, seed=0)
    odd = build_feature_table([ImageMeasurement(k1=0.15, k2=-0.05)], "distortion")
    predictions = model.predict(odd)
    assert predictions.unknown.tolist() == [True]
    assert predictions.open_set_reason[0].startswith("distortion does not fit")


def test_leave_one_camera_out_rates(clusters, kharrazi_names):
    measurements, labels = clusters(4, 30, seed=13)
    table = build_feature_table(measurements, "kharrazi", kharrazi_names)
    result = leave_one_camera_out(table, labels, train_per_camera=15, seed=0)
    assert result.n_unknown == 4 * 30
    assert result.n_known == 4 * 3 * 15
    assert result.rejection_rate > 0.9
    assert result.false_rejection_rate < 0.15
    assert set(result.rejection_rate_by_camera) == {f"camera_{i}" for i in range(4)}


def test_leave_one_camera_out_overlapping_cameras_not_rejected(clusters, kharrazi_names):
    # Cameras that look alike: a left-out one is indistinguishable from the
    # enrolled ones, so it must mostly be accepted (the measure is not rigged).
    measurements, labels = clusters(3, 30, seed=17, separation=0.0)
    table = build_feature_table(measurements, "kharrazi", kharrazi_names)
    result = leave_one_camera_out(table, labels, train_per_camera=15, seed=0)
    assert result.rejection_rate < 0.3



def test_tested_cameras_references_are_rescored_with_the_photo_among_them():
    # Full conformal: cam0's references are scored again with the photo among
    # cam0's (n others each, like the photo); the other cameras' scores are
    # the fitted ones.  Every p-value is a rank among all N + 1 scores.
    rng = np.random.default_rng(4)
    _, values, labels = _gaussian_cameras(rng, 3, 6, 2)
    group = fit_open_set(values, labels, [("lens", (0, 1), None)]).groups[0]
    photo = values[labels == "cam0"].mean(axis=0, keepdims=True) + 3.0
    scores = group.augmented_scores(photo, "cam0")
    own = group.reference_labels == "cam0"
    assert np.array_equal(scores[:-1][~own], group.calibration[~own])
    assert np.all(np.abs(scores[:-1][own] - group.calibration[own]) > 1e-9)
    assert scores[-1] == pytest.approx(group.scores(photo, ["cam0"])[0])
    reference_p, p = group.augmented_p(photo, "cam0")
    assert p == pytest.approx(np.mean(scores >= scores[-1]))
    assert np.allclose(reference_p, [np.mean(scores >= s) for s in scores[:-1]])
    assert p == pytest.approx(group.p_values(photo, ["cam0"])[0])
    assert group.augmented_p(photo, "cam9") is None


def _sessions_of_cameras(rng, centres, n_sessions, per_session, offset):
    """Photos in shooting sessions: each session shifts its camera's mean (a
    scene, a light), its photos scatter about that."""
    rows, labels, sessions = [], [], []
    for k, centre in enumerate(centres):
        for _ in range(n_sessions):
            shifted = centre + rng.normal(scale=offset, size=centre.shape)
            rows.append(shifted + rng.normal(size=(per_session, len(centre))))
            labels += [f"cam{k}"] * per_session
            sessions += [len(set(sessions)) + 1] * per_session
    return np.vstack(rows), np.asarray(labels), np.asarray(sessions)


def test_session_blocked_calibration_holds_alpha_on_new_sessions():
    rng = np.random.default_rng(1)
    centres = rng.normal(scale=8.0, size=(4, 3))
    values, labels, sessions = _sessions_of_cameras(rng, centres, 5, 4, 1.0)
    fresh, fresh_labels, _ = _sessions_of_cameras(rng, centres, 30, 3, 1.0)
    group = [("lens", (0, 1, 2), None)]
    alone = fit_open_set(values, labels, group, alpha=0.05)
    blocked = fit_open_set(values, labels, group, alpha=0.05, sessions=sessions)
    # A reference left out alone keeps its session's siblings: new sessions'
    # photos look stranger than the calibration says (measured ~15 %).
    assert alone.evaluate(fresh, list(fresh_labels)).rejected.mean() > 0.10
    assert 0.01 < blocked.evaluate(fresh, list(fresh_labels)).rejected.mean() < 0.085


def test_distinct_sessions_are_leave_one_out_and_one_session_falls_back():
    rng = np.random.default_rng(2)
    _, values, labels = _gaussian_cameras(rng, 3, 8, 3)
    alone = fit_group_novelty(values, labels, "lens", (0, 1, 2))
    distinct = fit_group_novelty(values, labels, "lens", (0, 1, 2),
                                 sessions=np.arange(len(labels)) + 100)
    np.testing.assert_allclose(distinct.calibration, alone.calibration)
    # cam0 shot in one session: nothing would be left to score against, so
    # its references are left out alone; cam1 in two sessions of four.
    sessions = np.concatenate([np.zeros(8), np.repeat([1, 2], 4), np.arange(3, 11)])
    blocked = fit_group_novelty(values, labels, "lens", (0, 1, 2), sessions=sessions)
    cam0, cam1 = labels == "cam0", labels == "cam1"
    np.testing.assert_allclose(blocked.calibration[cam0], alone.calibration[cam0])
    assert np.all(blocked.calibration[cam1] != alone.calibration[cam1])
    # The photo's full conformal rescoring leaves the same blocks out: cam1's
    # first reference against its other session's four and the photo.
    own = np.flatnonzero(blocked.reference_labels == "cam1")
    photo = values[cam1].mean(axis=0, keepdims=True)
    rescored = blocked.augmented_scores(photo, "cam1")
    z = blocked.reference_z
    rest = np.vstack([z[own[4:]], blocked.project(photo)])
    mean, precision = _shrunk(rest, blocked.reference_pooled[own[0]], blocked.prior_images)
    assert rescored[own[0]] == pytest.approx(_mahalanobis(z[own[0]], mean, precision)[0])
