from dataclasses import replace

import numpy as np
import pytest
import sklearn

from lensprint.plugin.registry.classifier import train_camera_model
from lensprint.plugin.registry.features import build_feature_table


def _split(n, seed, n_train):
    order = np.random.default_rng(seed).permutation(n)
    return order[:n_train], order[n_train:]


def test_separable_clusters_are_classified(clusters, kharrazi_names):
    measurements, labels = clusters(4, 30, seed=11)
    table = build_feature_table(measurements, "all", kharrazi_names)
    labels = np.asarray(labels)
    train, test = _split(len(labels), 0, 60)
    model = train_camera_model(table.rows(train), labels[train], seed=0)
    predictions = model.predict(table.rows(test))
    accuracy = np.mean(np.asarray(predictions.predicted) == labels[test])
    assert accuracy >= 0.95
    assert np.allclose(predictions.probabilities.sum(axis=1), 1.0)
    assert predictions.scorable.all()
    # The prediction is the argmax of the calibrated probabilities.
    argmax = [model.classes[i] for i in predictions.probabilities.argmax(axis=1)]
    assert list(predictions.predicted) == argmax


def test_random_labels_are_not_learned(clusters, kharrazi_names):
    # Guards against a classifier that reads its answer from somewhere else:
    # shuffled labels on one cluster must give chance-level accuracy.
    measurements, _ = clusters(1, 120, seed=5)
    labels = np.asarray(["a", "b", "c"] * 40)
    table = build_feature_table(measurements, "kharrazi", kharrazi_names)
    model = train_camera_model(table.rows(range(60)), labels[:60], seed=0)
    predicted = np.asarray(model.predict(table.rows(range(60, 120))).predicted)
    accuracy = np.mean(predicted == labels[60:])
    assert accuracy < 0.6


def test_unmeasured_k_scored_by_fallback_model(clusters, kharrazi_names):
    measurements, labels = clusters(3, 30, seed=2, unmeasured_fraction=0.3)
    table = build_feature_table(measurements, "all", kharrazi_names)
    model = train_camera_model(table, labels, seed=0)
    predictions = model.predict(table)
    assert predictions.scorable.all()
    unmeasured = [not m.has_distortion for m in measurements]
    used = {predictions.groups_used[i] for i in np.flatnonzero(unmeasured)}
    assert used == {("kharrazi",)}
    assert {s.groups for s in model.summary} == {("distortion", "kharrazi"), ("kharrazi",)}


def test_distortion_only_cannot_score_unmeasured(clusters):
    measurements, labels = clusters(3, 20, seed=4, unmeasured_fraction=0.25)
    table = build_feature_table(measurements, "distortion")
    predictions = train_camera_model(table, labels, seed=0).predict(table)
    unmeasured = np.array([not m.has_distortion for m in measurements])
    assert not predictions.scorable[unmeasured].any()
    assert predictions.scorable[~unmeasured].all()
    assert all(predictions.predicted[i] is None for i in np.flatnonzero(unmeasured))
    assert np.isnan(predictions.probabilities[unmeasured]).all()


def test_small_classes_adapt_folds(clusters, kharrazi_names):
    measurements, labels = clusters(3, 3, seed=9)
    table = build_feature_table(measurements, "kharrazi", kharrazi_names)
    model = train_camera_model(table, labels, seed=0)
    assert model.summary[0].cv_folds == 3


def test_training_summary(clusters, kharrazi_names):
    measurements, labels = clusters(3, 12, seed=1)
    table = build_feature_table(measurements, "all", kharrazi_names)
    model = train_camera_model(table, labels, seed=0)
    summary = model.summary[0]
    assert summary.n_per_class == {"camera_0": 12, "camera_1": 12, "camera_2": 12}
    assert np.asarray(summary.cv_confusion).sum(axis=1).tolist() == [12, 12, 12]
    assert summary.feature_names == table.columns
    # Fused sub-model: no single C, gamma; each group classifier has its own.
    assert summary.fusion == "product" and summary.C is None
    assert [c.groups for c in summary.components] == [("distortion",), ("kharrazi",)]
    assert all(c.C > 0 and c.gamma > 0 for c in summary.components)
    kharrazi_only = model.summary[1]
    assert kharrazi_only.fusion == "single" and kharrazi_only.C > 0 and kharrazi_only.gamma > 0


def test_needs_two_trainable_cameras(clusters, kharrazi_names):
    measurements, labels = clusters(2, 5, seed=0)
    table = build_feature_table(measurements, "kharrazi", kharrazi_names)
    with pytest.raises(ValueError, match="two cameras"):
        train_camera_model(table.rows(range(6)), labels[:6])


def _fused_with_rare_k(clusters, kharrazi_names, measured):
    """3 cameras, 10 references each, camera_2's k measured on `measured` of
    them; the model trained on those and the other photos to test."""
    measurements, labels = clusters(3, 16, seed=3)
    labels = np.asarray(labels)
    train = np.concatenate([np.flatnonzero(labels == c)[:10] for c in np.unique(labels)])
    test = np.setdiff1d(np.arange(len(labels)), train)
    rare = [i for i in train if labels[i] == "camera_2"][measured:]
    refs = [replace(m, k1=None, k2=None) if i in rare else m
            for i, m in enumerate(measurements)]
    table = build_feature_table(refs, "all", kharrazi_names)
    return labels, test, table, train_camera_model(table.rows(train), labels[train], seed=0)


def test_camera_with_k_too_rarely_measured_stays_in_the_fused_model(clusters, kharrazi_names):
    # camera_2's k was measured on one reference only: the distortion classifier
    # cannot know it, so it is neutral on it, and its photos with k measured are
    # still scored by the fused sub-model (not forced onto the other cameras, nor
    # sent to the sub-model without distortion).
    labels, test, table, model = _fused_with_rare_k(clusters, kharrazi_names, measured=1)
    fused = model.submodels[0]
    assert fused.summary.fusion == "product"
    assert fused.classes == ("camera_0", "camera_1", "camera_2")
    assert fused.summary.n_per_class["camera_2"] == 0
    distortion = fused.components[0]
    assert "camera_2" not in distortion.summary.classes
    posterior, prior = distortion.fusion_terms(table.values[test], fused.classes)
    assert np.all(posterior[:, 2] == 1.0) and np.all(prior[:, 2] == 1.0)
    assert np.allclose(posterior[:, :2].sum(axis=1), 1.0)
    predictions = model.predict(table.rows(test))
    own = labels[test] == "camera_2"
    assert {predictions.groups_used[i] for i in np.flatnonzero(own)} == {
        ("distortion", "kharrazi")}
    assert np.mean(np.asarray(predictions.predicted)[own] == "camera_2") >= 0.8


def test_camera_with_two_fused_rows_leaves_the_temperature_fitted(clusters, kharrazi_names):
    # camera_2's k was measured on 2 of its 10 references: the distortion
    # classifier knows it, but a training fold of the out-of-fold posteriors
    # would hold one of its rows.  The fusion weights and temperature are then
    # chosen on the other cameras' rows instead of falling back to T = 1 and no
    # reliability diagram for the whole sub-model (the real-photo ECE regression).
    measurements, labels = clusters(4, 10, seed=5)
    labels = np.asarray(labels)
    rare = np.flatnonzero(labels == "camera_2")[2:]
    refs = [replace(m, k1=None, k2=None) if i in rare else m
            for i, m in enumerate(measurements)]
    table = build_feature_table(refs, "all", kharrazi_names)
    model = train_camera_model(table, labels, seed=0)
    fused = model.submodels[0]
    assert fused.summary.fusion == "product"
    assert fused.summary.n_per_class["camera_2"] == 2
    assert "camera_2" in fused.components[0].summary.classes
    assert fused.summary.reliability is not None
    assert fused.summary.reliability["n"] == 30
    assert fused.summary.temperature != 1.0


def test_group_is_neutral_in_fusion_on_a_camera_it_saw_twice(clusters, kharrazi_names):
    # camera_2's k was measured on 2 of its references: the distortion
    # classifier learned it from 2 points, outside the out-of-fold rows that
    # chose the fusion weights, so fused it is neutral there (likelihood ratio
    # 1) while it still scores camera_2 alone and the other cameras fused.
    labels, test, table, model = _fused_with_rare_k(clusters, kharrazi_names, measured=2)
    fused = model.submodels[0]
    distortion = fused.components[0]
    assert distortion.summary.n_per_class["camera_2"] == 2
    assert "camera_2" in distortion.summary.classes
    posterior, prior = distortion.fusion_terms(table.values[test], fused.classes)
    assert np.all(posterior[:, 2] == 1.0) and np.all(prior[:, 2] == 1.0)
    assert np.allclose(posterior[:, :2].sum(axis=1), 1.0)
    assert not np.allclose(posterior[:, 0], posterior[0, 0])
    predictions = model.predict(table.rows(test))
    assert np.mean(np.asarray(predictions.predicted) == labels[test]) >= 0.8
