import numpy as np

from lensprint.plugin.registry.calibration import apply_temperature, fit_temperature
from lensprint.plugin.registry.classifier import train_camera_model
from lensprint.plugin.registry.features import build_feature_table


def _flat_posteriors(rng, n, k, accuracy, top):
    """Posteriors whose argmax is right with `accuracy` but whose top value is `top`."""
    truth = rng.integers(0, k, n)
    guess = np.where(rng.random(n) < accuracy, truth, (truth + 1) % k)
    p = np.full((n, k), (1 - top) / (k - 1))
    p[np.arange(n), guess] = top
    return p, truth


def test_temperature_sharpens_underconfident_posteriors():
    rng = np.random.default_rng(0)
    p, truth = _flat_posteriors(rng, 30, 5, accuracy=0.9, top=0.35)
    t = fit_temperature(p, truth)
    assert t < 0.5
    sharpened = apply_temperature(p, t)
    assert np.allclose(sharpened.sum(axis=1), 1.0)
    assert (sharpened.argmax(axis=1) == p.argmax(axis=1)).all()
    # Calibrated: the mean top probability is near the accuracy (0.9), not 1/K.
    assert 0.75 < sharpened.max(axis=1).mean() < 0.97


def test_temperature_flattens_overconfident_and_stays_near_one_without_evidence():
    rng = np.random.default_rng(1)
    p, truth = _flat_posteriors(rng, 30, 4, accuracy=0.6, top=0.99)
    assert fit_temperature(p, truth) > 1.5
    assert fit_temperature(p[:0], truth[:0]) == 1.0
    # Two rows: the prior keeps T within a sane range instead of a certain answer.
    two, truth2 = _flat_posteriors(rng, 2, 4, accuracy=1.0, top=0.5)
    assert 0.1 < fit_temperature(two, truth2) < 1.0


def test_trained_model_records_its_temperature(clusters, kharrazi_names):
    measurements, labels = clusters(3, 8, seed=4)
    table = build_feature_table(measurements, "kharrazi", kharrazi_names)
    model = train_camera_model(table, labels, seed=0)
    summary = model.summary[0]
    assert summary.temperature > 0 and summary.temperature != 1.0
    sub = model.submodels[0]
    raw = sub.uncalibrated(table.values)
    assert np.allclose(sub.probabilities(table.values),
                       apply_temperature(raw, summary.temperature))
