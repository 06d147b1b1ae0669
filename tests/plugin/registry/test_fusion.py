"""The product rule (Kittler et al. 1998) and late fusion against one concatenated SVM."""

from dataclasses import replace

import numpy as np
import pytest

from lensprint.plugin.registry.classifier import FUSION_WEIGHTS, _fit_svm, train_camera_model
from lensprint.plugin.registry.features import ImageMeasurement, build_feature_table
from lensprint.plugin.registry.fusion import choose_weights, photo_reliability, product_rule

KHARRAZI_NAMES = tuple(f"stat_{i:02d}" for i in range(34))


def test_product_rule_is_the_exact_posterior_of_independent_groups():
    # Two discrete feature groups, conditionally independent given the class:
    # P(w | x1, x2) from the joint must equal the fused per-group posteriors.
    rng = np.random.default_rng(3)
    prior = np.array([0.5, 0.3, 0.2])
    like1 = rng.dirichlet(np.ones(4), size=3)  # P(x1 | w), (class, value)
    like2 = rng.dirichlet(np.ones(5), size=3)
    for x1 in range(4):
        for x2 in range(5):
            joint = prior * like1[:, x1] * like2[:, x2]
            exact = joint / joint.sum()
            p1 = prior * like1[:, x1] / (prior * like1[:, x1]).sum()
            p2 = prior * like2[:, x2] / (prior * like2[:, x2]).sum()
            fused = product_rule([p1[None], p2[None]], group_priors=[prior, prior], prior=prior)
            assert np.allclose(fused[0], exact, rtol=1e-12, atol=0)


def test_product_rule_with_one_group_and_uniform_priors():
    p = np.array([[0.7, 0.2, 0.1], [0.1, 0.1, 0.8]])
    assert np.allclose(product_rule([p]), p)
    # Uniform evidence from one group leaves the other's posterior unchanged.
    assert np.allclose(product_rule([p, np.full_like(p, 1 / 3)]), p)
    with pytest.raises(ValueError):
        product_rule([p, p[:, :2]])


def test_product_rule_takes_a_prior_per_row():
    rng = np.random.default_rng(4)
    p1, p2 = rng.dirichlet(np.ones(3), size=4), rng.dirichlet(np.ones(3), size=4)
    priors = rng.dirichlet(np.ones(3), size=4)  # each row from its own training fold
    fused = product_rule([p1, p2], group_priors=[priors, priors], prior=priors)
    for row in range(4):
        alone = product_rule([p1[row:row + 1], p2[row:row + 1]],
                             group_priors=[priors[row], priors[row]], prior=priors[row])
        assert np.allclose(fused[row], alone[0], rtol=1e-12, atol=0)


def _posteriors(truth, n_classes, informative, rng):
    """Rows leaning towards the true class when informative, random otherwise."""
    p = rng.dirichlet(np.ones(n_classes), size=truth.size)
    if informative:
        p[np.arange(truth.size), truth] += 1.0
    return p / p.sum(axis=1, keepdims=True)


def test_choose_weights_drops_a_group_that_only_adds_noise():
    rng = np.random.default_rng(5)
    classes = ("a", "b", "c")
    truth = rng.integers(0, 3, 300)
    y = np.asarray(classes)[truth]
    strong = _posteriors(truth, 3, True, rng)
    noise = _posteriors(truth, 3, False, rng)
    uniform = np.full(3, 1 / 3)
    weights, fused = choose_weights([strong, noise], [uniform, uniform], y, classes,
                                    (0.0, 0.5, 1.0))
    assert weights == (1.0, 0.0)
    assert np.allclose(fused, strong)
    # A second informative group is kept at full weight: its errors are independent.
    other = _posteriors(truth, 3, True, rng)
    weights, _ = choose_weights([strong, other], [uniform, uniform], y, classes,
                                (0.0, 0.5, 1.0))
    assert weights == (1.0, 1.0)
    with pytest.raises(ValueError, match="candidates"):
        choose_weights([strong, other], [uniform, uniform], y, classes, ())


def _strong_and_weak(seed, n_cameras=5, n_per_camera=60):
    """Distortion well separated (2 dims); 34 Kharrazi dims each barely separated."""
    rng = np.random.default_rng(seed)
    k_centres = rng.normal(scale=5.0, size=(n_cameras, 2))
    stat_centres = rng.normal(scale=0.3, size=(n_cameras, 34))
    measurements, labels = [], []
    for camera in range(n_cameras):
        for _ in range(n_per_camera):
            k = k_centres[camera] + rng.normal(size=2)
            s = stat_centres[camera] + rng.normal(size=34)
            measurements.append(ImageMeasurement(
                k1=0.01 * k[0], k2=0.01 * k[1],
                kharrazi=dict(zip(KHARRAZI_NAMES, s.tolist(), strict=True))))
            labels.append(f"camera_{camera}")
    return measurements, np.asarray(labels)


def test_fusion_beats_concatenated_svm_when_one_group_is_weak():
    measurements, labels = _strong_and_weak(seed=0)
    order = np.random.default_rng(0).permutation(len(labels))
    train, test = order[:150], order[150:]
    accuracy = {}
    for feature_set in ("distortion", "all"):
        table = build_feature_table(measurements, feature_set, KHARRAZI_NAMES)
        model = train_camera_model(table.rows(train), labels[train], seed=0,
                                   cross_validated_summary=False)
        predicted = np.asarray(model.predict(table.rows(test)).predicted)
        accuracy[feature_set] = np.mean(predicted == labels[test])
    # The previous classifier: one calibrated RBF SVM on all 36 standardised columns.
    table = build_feature_table(measurements, "all", KHARRAZI_NAMES)
    concatenated = _fit_svm(table.values[train], labels[train], seed=0)[0]
    accuracy["concatenated"] = np.mean(concatenated.predict(table.values[test]) == labels[test])
    assert accuracy["all"] >= accuracy["concatenated"] + 0.08
    assert accuracy["all"] >= accuracy["distortion"] - 0.01


def test_weighted_product_rule():
    p1 = np.array([[0.6, 0.3, 0.1]])
    p2 = np.array([[0.1, 0.1, 0.8]])
    # Weight 0 drops a group; weight 1 is the product rule.
    assert np.allclose(product_rule([p1, p2], weights=[1.0, 0.0]), p1)
    assert np.allclose(product_rule([p1, p2], weights=[1.0, 1.0]), product_rule([p1, p2]))
    half = p1 * np.sqrt(p2)
    assert np.allclose(product_rule([p1, p2], weights=[1.0, 0.5]), half / half.sum())


def test_fused_submodel_records_its_weights(clusters, kharrazi_names):
    measurements, labels = clusters(3, 12, seed=1)
    table = build_feature_table(measurements, "all", kharrazi_names)
    summary = train_camera_model(table, labels, seed=0).summary[0]
    assert summary.fusion == "product"
    assert 1.0 in summary.weights and set(summary.weights) <= set(FUSION_WEIGHTS)


def test_photo_reliability_is_the_precision_relative_to_the_references():
    factor = photo_reliability(np.array([0.001, 0.002, 0.004, np.nan, 0.0]), 0.002)
    wide = photo_reliability(np.array([0.004]), 0.002, spread=0.004)
    assert factor.tolist() == [1.0, 1.0, 0.25, 1.0, 1.0]
    assert photo_reliability(np.array([0.5]), None).tolist() == [1.0]
    assert wide[0] == pytest.approx((0.004**2 + 0.002**2) / (2 * 0.004**2))


def test_product_rule_takes_a_weight_per_row():
    a = np.array([[0.9, 0.1], [0.9, 0.1]])
    b = np.array([[0.2, 0.8], [0.2, 0.8]])
    fused = product_rule([a, b], weights=[np.array([1.0, 0.0]), 1.0])
    assert np.allclose(fused[0], product_rule([a[:1], b[:1]])[0])
    assert np.allclose(fused[1], b[1])  # the first group weighted out on row 1


def test_fused_submodel_weights_distortion_per_photo(clusters, kharrazi_names):
    measurements, labels = clusters(3, 10, seed=6)
    table = build_feature_table(measurements, "all", kharrazi_names)
    fused = train_camera_model(table, labels, seed=0).submodels[0]
    assert fused.summary.fusion == "product"
    # Kept only when it makes fewer out-of-fold errors on the references:
    # either way the choice is recorded.
    assert fused.summary.reference_displacement_std in (
        None, pytest.approx(float(np.nanmedian(table.covered_displacement_std))))
    fused = replace(fused, summary=replace(
        fused.summary, reference_displacement_std=float(
            np.nanmedian(table.covered_displacement_std)), displacement_spread=0.01))
    vague = table.covered_displacement_std * 1e3  # k measured a thousand times worse
    p_vague = fused.uncalibrated(table.values, vague)
    kharrazi = fused.components[1].probabilities(table.values, fused.classes)
    # With the distortion group weighted out, what is left is the Kharrazi group's answer.
    assert (p_vague.argmax(axis=1) == kharrazi.argmax(axis=1)).all()
    off = train_camera_model(table, labels, seed=0, per_photo_weighting=False).submodels[0]
    assert off.summary.reference_displacement_std is None
