"""Probabilities that mean what they say with 5-20 references per camera: a
prior-regularised temperature on the pooled out-of-fold posteriors.

The per-group SVMs are Platt-scaled (Platt 1999) one class against the rest on
each fold's held-out images; with five references a class's sigmoid is fitted on
one or two positives, and the renormalised, product-fused posterior comes out far
too flat (realdev, Kharrazi alone, 5 references: stated top probability 0.35 on
average where 89 % of the answers are right, an expected calibration error of
0.54).  One temperature for the whole posterior (Guo, Pleiss, Sun & Weinberger
2017, "On calibration of modern neural networks", ICML) has a single parameter,
so the 25-30 out-of-fold rows of a small enrollment estimate it; a Gaussian prior
on log T (maximum a posteriori) keeps it near 1 when those rows say little, so
it neither collapses the answer towards 1/K nor makes it certain on a handful of
lucky folds.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.optimize import minimize_scalar

# Standard deviation of the Gaussian prior on log T: T within e^(+-2) ~ [0.14, 7.4]
# at two standard deviations.
LOG_TEMPERATURE_PRIOR_SD = 1.0
# The logarithm's floor (as the product rule's).
FLOOR = 1e-6


def apply_temperature(probabilities: np.ndarray, temperature: float) -> np.ndarray:
    """``p^(1/T)`` renormalised per row (T < 1 sharpens, T > 1 flattens)."""
    log_p = np.log(np.clip(np.asarray(probabilities, dtype=float), FLOOR, None)) / temperature
    log_p -= log_p.max(axis=1, keepdims=True)
    p = np.exp(log_p)
    return p / p.sum(axis=1, keepdims=True)


def fit_temperature(probabilities: np.ndarray, truth: np.ndarray,
                    prior_sd: float = LOG_TEMPERATURE_PRIOR_SD) -> float:
    """MAP temperature of out-of-fold posteriors.

    Parameters
    ----------
    probabilities : numpy.ndarray
        (n, n_classes) out-of-fold posteriors.
    truth : numpy.ndarray of int
        (n,) column of each row's true class.
    prior_sd : float
        Standard deviation of the zero-mean Gaussian prior on log T.

    Returns
    -------
    float
        T minimising the summed negative log-likelihood plus
        ``(log T)^2 / (2 prior_sd^2)``; 1 for no rows.
    """
    if len(truth) == 0:
        return 1.0
    rows = np.arange(len(truth))

    def objective(log_t: float) -> float:
        p = apply_temperature(probabilities, float(np.exp(log_t)))
        nll = -np.sum(np.log(np.clip(p[rows, truth], FLOOR, None)))
        return float(nll + log_t ** 2 / (2 * prior_sd ** 2))

    found = minimize_scalar(objective, bounds=(-4.0, 4.0), method="bounded")
    return float(np.exp(found.x))


# Bin edges of the reliability diagram: finer at the top, where attributions are
# stated.
RELIABILITY_EDGES = (0.0, 0.2, 0.4, 0.6, 0.8, 0.9, 1.0001)


def reliability_diagram(top_probability: np.ndarray, correct: np.ndarray) -> dict:
    """Reliability diagram (DeGroot & Fienberg 1983) of stated top probabilities.

    Parameters
    ----------
    top_probability : numpy.ndarray
        (n,) stated probability of each answer.
    correct : numpy.ndarray of bool
        (n,) whether the answer was right.

    Returns
    -------
    dict
        ``bins``: per non-empty bin its ``bin`` [low, high], ``n``,
        ``mean_probability`` and ``accuracy``; ``ece``: the expected calibration
        error, the bin-size-weighted mean gap between the two (Naeini, Cooper &
        Hauskrecht 2015); ``n``.
    """
    p = np.asarray(top_probability, dtype=float)
    hit = np.asarray(correct, dtype=float)
    bins, ece = [], 0.0
    for low, high in itertools.pairwise(RELIABILITY_EDGES):
        inside = (p >= low) & (p < high)
        if inside.any():
            stated, accuracy = float(p[inside].mean()), float(hit[inside].mean())
            bins.append({"bin": [low, min(high, 1.0)], "n": int(inside.sum()),
                         "mean_probability": stated, "accuracy": accuracy})
            ece += float(inside.sum()) / len(p) * abs(stated - accuracy)
    return {"bins": bins, "ece": float(ece), "n": len(p)}
