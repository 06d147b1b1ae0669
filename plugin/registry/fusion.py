"""Late fusion of per-group classifiers: the product rule.

Kittler, Hatef, Duin & Matas 1998, "On combining classifiers" (IEEE TPAMI 20(3),
226-239, doi:10.1109/34.667881), eq. 11: when the R feature groups x_1..x_R of an
image are conditionally independent given its class w,

    P(w | x_1..x_R)  =  P(w)^(1-R) prod_i P(w | x_i)  /  sum_w' (same),

so calibrated class probabilities of one classifier per group combine into the
posterior of all groups exactly, and a group that cannot tell two cameras apart
(probabilities near equal) leaves the other group's answer unchanged instead of
diluting it, as weak columns dilute strong ones in one RBF distance. Computed as a
sum of log-probabilities, renormalised (log-sum-exp), with probabilities floored at
`PROBABILITY_FLOOR` so one overconfident zero cannot veto the other groups.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

# Calibrated (Platt) probabilities are never exactly 0 in theory; the floor guards
# the logarithm and bounds the veto of one group at a likelihood ratio of 1e6.
PROBABILITY_FLOOR = 1e-6
# Every class needs this many images in a sub-model: calibration needs at least
# two stratified folds, each holding one image of every class (`classifier`,
# which re-exports it; defined here so that `FUSION_MIN_REFERENCES` follows it).
MIN_IMAGES_PER_CLASS = 2
# References of a camera a group needs before the fused posterior trusts that
# group on it: the fusion weights and temperature are fitted on out-of-fold
# posteriors that refit the Platt calibration on every training fold, which
# needs 2 images of the camera there, so only cameras with more than 2 rows are
# in that fit (`classifier._calibration_rows`).  A group's posterior on a camera
# it saw twice (k measured on 2 of 5 references) was never checked out of fold,
# and its SVM learned the camera from 2 points: fused, it is neutral there
# (`camera_model.GroupClassifier.fusion_terms`), as on a camera it never saw.
FUSION_MIN_REFERENCES = MIN_IMAGES_PER_CLASS + 1


def product_rule(
    probabilities: Sequence[np.ndarray],
    group_priors: Sequence[np.ndarray] | None = None,
    prior: np.ndarray | None = None,
    floor: float = PROBABILITY_FLOOR,
    weights: Sequence[float] | None = None,
) -> np.ndarray:
    """Combine per-group posteriors with the product rule (Kittler et al. 1998).

    Computes ``P(w) prod_i P_i(w | x_i) / P_i(w)``, renormalised: with one common
    prior this is Kittler et al.'s eq. 11; separate `group_priors` allow groups
    trained on different images (a Kharrazi classifier also sees the images whose
    k could not be measured).

    Parameters
    ----------
    probabilities : sequence of numpy.ndarray
        R arrays (n, n_classes), each row a posterior over the same classes in
        the same column order.
    group_priors : sequence of numpy.ndarray, optional
        R arrays (n_classes,), or (n, n_classes) for a prior per row (out-of-fold
        predictions, each from its own training fold): the class priors each
        group's posterior was trained with, divided out. Default uniform.
    prior : numpy.ndarray, optional
        (n_classes,) or (n, n_classes) prior of the fused posterior. Default
        uniform.
    floor : float
        Probabilities (and priors) are clipped to at least this before the
        logarithm.
    weights : sequence of (float or numpy.ndarray), optional
        Exponent of each group's likelihood ratio ``P_i(w | x_i) / P_i(w)``: the
        weighted product (logarithmic opinion pool, Genest & Zidek 1986,
        "Combining probability distributions", Statistical Science 1(1)), which
        tempers a group whose probabilities are overconfident or not independent
        of the others; an (n,) array gives each row its own weight (the photo's
        own reliability, `photo_reliability`). Default all 1 (the product rule).

    Returns
    -------
    numpy.ndarray
        (n, n_classes) fused posterior, rows summing to 1.

    Raises
    ------
    ValueError
        If no group is given or the shapes differ.
    """
    if len(probabilities) == 0:
        raise ValueError("probabilities: at least one group is required")
    shape = np.shape(probabilities[0])
    if len(shape) != 2 or any(np.shape(p) != shape for p in probabilities):
        raise ValueError("probabilities: all groups need the same (n, n_classes) shape")
    if group_priors is not None and len(group_priors) != len(probabilities):
        raise ValueError("group_priors: one prior per group is required")
    if weights is not None and len(weights) != len(probabilities):
        raise ValueError("weights: one weight per group is required")
    log_p = np.zeros(shape)
    for i, p in enumerate(probabilities):
        term = np.log(np.clip(np.asarray(p, dtype=float), floor, None))
        if group_priors is not None:
            term = term - np.log(np.clip(np.asarray(group_priors[i], dtype=float), floor, None))
        weight = 1.0 if weights is None else np.asarray(weights[i], dtype=float)
        log_p += (weight[:, None] if np.ndim(weight) else weight) * term
    if prior is not None:
        log_p += np.log(np.clip(np.asarray(prior, dtype=float), floor, None))
    log_p -= log_p.max(axis=1, keepdims=True)
    fused = np.exp(log_p)
    return fused / fused.sum(axis=1, keepdims=True)


def choose_weights(
    parts: Sequence[np.ndarray],
    priors: Sequence[np.ndarray],
    y: np.ndarray,
    classes: Sequence[str],
    candidates: Sequence[float],
    row_factors: Sequence[np.ndarray | None] | None = None,
) -> tuple[tuple[float, ...], np.ndarray]:
    """Pool weights for `product_rule`, chosen on out-of-fold posteriors.

    Either the first group (distortion) keeps weight 1 and every other group gets
    the same weight from `candidates`, or the others keep 1 and the first gets it:
    the pair whose fused prediction makes the fewest out-of-fold errors wins,
    ties broken by the smaller log-loss, then by the first group at full weight
    (Genest & Zidek 1986's pool, fitted as a one-parameter model).  Both single
    groups (weight 0 on the other) are among the candidates when 0 is, so the
    fused answer is measured against each group alone on the same folds: a group
    that only adds errors (real k spread 2-3x its stated uncertainty, noisy
    statistics) is weighted down by its measured reliability.

    Parameters
    ----------
    parts : sequence of numpy.ndarray
        R out-of-fold posteriors (n, n_classes), columns in `classes` order.
    priors : sequence of numpy.ndarray
        Each group's training prior, (n_classes,) or per row (n, n_classes); the
        first is also the prior of the fused posterior.
    y : numpy.ndarray
        True class of each row.
    classes : sequence of str
    candidates : sequence of float
        Weights to try.
    row_factors : sequence of (numpy.ndarray or None), optional
        Per group, an (n,) factor multiplying its weight on each row (the
        photo's own reliability, `photo_reliability`); None = 1.

    Returns
    -------
    weights : tuple of float
        One per group.
    fused : numpy.ndarray
        The fused out-of-fold posterior with those weights.
    """
    truth = np.array([list(classes).index(c) for c in y])
    best: tuple[tuple[int, float], tuple[float, ...], np.ndarray] | None = None
    pairs = [(1.0, *([float(w)] * (len(parts) - 1))) for w in candidates]
    pairs += [(float(w), *([1.0] * (len(parts) - 1))) for w in candidates if float(w) != 1.0]
    factors = list(row_factors) if row_factors is not None else [None] * len(parts)
    for weights in pairs:
        per_row = [w if f is None else w * f for w, f in zip(weights, factors, strict=True)]
        fused = product_rule(parts, group_priors=priors, prior=priors[0], weights=per_row)
        score = out_of_fold_score(fused, truth)
        if best is None or score < best[0]:
            best = (score, weights, fused)
    if best is None:
        raise ValueError("candidates: at least one weight is required")
    return best[1], best[2]


def out_of_fold_score(fused: np.ndarray, truth: np.ndarray) -> tuple[int, float]:
    """(errors, log-loss) of a fused out-of-fold posterior: what the fusion's
    choices minimise, in that order."""
    errors = int(np.sum(fused.argmax(axis=1) != truth))
    loss = float(-np.mean(np.log(np.clip(fused[np.arange(len(truth)), truth],
                                         PROBABILITY_FLOOR, None))))
    return errors, loss


def photo_reliability(stated_std: np.ndarray, reference_std: float | None,
                      spread: float = 0.0) -> np.ndarray:
    """Per-photo factor on the distortion group's weight: the precision of the
    photo's displacement as evidence of its camera relative to a typical
    reference's, ``min(1, (spread² + reference_std²) / (spread² + stated_std²))``.

    What separates a photo from its camera's mean is the camera's own
    shot-to-shot spread plus the photo's measurement error; the weight of a
    Gaussian log-likelihood scales with that total precision.  A photo measured
    as well as a typical reference (or better) keeps the group's weight; one
    whose lines leave an error much larger than the spread gets a fraction, so a
    poorly measured k no longer outvotes the Kharrazi statistics as confidently
    as a well measured one, while photos whose error is small beside the spread
    (all of a simulated set's) keep it.  NaN (k stated without uncertainty) or
    no `reference_std` gives 1.

    Parameters
    ----------
    stated_std : numpy.ndarray
        (n,) `FeatureTable.covered_displacement_std` of the photos.
    reference_std : float or None
        The references' median of the same.
    spread : float
        Pooled within-camera standard deviation of the displacement at r = 1
        over the references (same unit, half-diagonals).
    """
    stated = np.asarray(stated_std, dtype=float)
    if reference_std is None or not np.isfinite(reference_std) or reference_std <= 0:
        return np.ones(len(stated))
    spread2 = float(spread) ** 2 if np.isfinite(spread) else 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        factor = np.minimum(1.0, (spread2 + reference_std**2) / (spread2 + stated**2))
    return np.where(np.isfinite(factor), factor, 1.0)
