"""Distortion novelty from the photo's own stated uncertainty: does its
displacement curve, where its lines are, fit the predicted camera's lens?

The Mahalanobis test of `openset` on the distortion columns treats every photo's
(k1, k2) as equally precise.  It is not: a photo whose lines reach r = 0.5
measures its corner extrapolation 5-50x less precisely than one whose lines
reach the corner, and on realdev the stated uncertainty tracks how atypical a
photo's k is for its camera (Spearman 0.41, `stabilise`).  So a stranger's
lens must be told apart from a known photo with a poor measurement by the
photo's own error bars.

Model (a random-effects model, DerSimonian & Laird 1986, "Meta-analysis in
clinical trials", Controlled Clinical Trials 7(3); here bivariate): a photo i of
camera c states k̂_i = k_c + u_i + e_i, with e_i ~ N(0, S_i) its stated error
(k1_std, k2_std, k1_k2_correlation) and u_i ~ N(0, Σ_c) what the stated error
does not cover (focus, zoom, the estimator's unstated errors: real spread is 2-3x
the stated one).  Σ is pooled over the enrolled cameras by moments (each
camera's residuals about its precision-weighted mean, minus their stated
covariances, projected on the positive semi-definite cone), and each camera's
own excess is shrunk towards it as if `openset.PRIOR_IMAGES` more images had it.

Non-conformity of a photo (k̂, S, covered radius R) against camera c: the
largest standardised difference of the two displacement curves within the radius
the photo's lines cover,

    s = max_{0 < r <= R} |b_r·(k̂ - k_c)| / sqrt(b_r·(S + Σ_c + V_c)·b_r),
    b_r = (r³, r⁵),

V_c being the uncertainty of the camera's mean.  Beyond R the photo measured
nothing, so a difference there (all extrapolation) is no evidence; within R
photos with large and small stated uncertainty give exchangeable scores.  The
scores of the references, each left out of its camera's mean, spread and the
pooled spread, are kept as the test's check.  Its p-value is parametric (a
chi-square tail, `curve_p_values`), not conformal: with 5 references per camera
and k measured on about 60 % of real photos, 12-17 pooled references leave a
conformal p-value of at least 1/18 > 0.05, so the distortion group could never
reject (session 5: 0 % of strangers, real and simulated).  `openset.OpenSetTest`
joins it to the conformal groups by a weighted union bound.

Measured (leave one camera out, 5 references per camera, strangers / known
photos with k measured, bench/identify_real.py ``picture``): the distortion
group alone at alpha = 0.05, realdev 40.0 % / 3.7 % (80 / 296 photos),
simulated 87.7 % / 9.5 % (81 / 243; the Mahalanobis test on the columns
rejected 0 % of strangers on both).  Before the references' scale
(`reference_scale`), at p <= 0.01, known photos were rejected at 2.7 % real and
1.2 % simulated, the references' own leave-one-out photos at 1.1 % and 6.1 %:
the model is not exact, which is why it gets a small share of alpha beside the
Kharrazi test.  Real known photos differ from the references in scene (realdev's
README), so their rejection is measured, not guaranteed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from lensprint.plugin.registry.features import FeatureTable

#: Radii (fractions of the covered radius) at which the curves are compared.
_RADIUS_FRACTIONS = np.linspace(0.05, 1.0, 20)
#: Fixed-point iterations of the pooled spread (it settles within a few).
_SPREAD_ITERATIONS = 8


@dataclass(frozen=True)
class CameraLens:
    """One camera's lens as its references state it.

    Attributes
    ----------
    mean : numpy.ndarray
        (2,) precision-weighted mean (k1, k2).
    spread : numpy.ndarray
        (2, 2) Σ_c, shot-to-shot spread beyond the stated errors.
    mean_covariance : numpy.ndarray
        (2, 2) V_c, uncertainty of `mean`.
    """

    mean: np.ndarray
    spread: np.ndarray
    mean_covariance: np.ndarray


def _psd(matrix: np.ndarray) -> np.ndarray:
    values, vectors = np.linalg.eigh((matrix + matrix.T) / 2)
    return (vectors * np.maximum(values, 0.0)) @ vectors.T


def _lens(k: np.ndarray, stated: np.ndarray, spread: np.ndarray) -> CameraLens:
    """Precision-weighted mean of rows `k` with stated covariances `stated`
    given the spread."""
    ridge = 1e-12 * np.eye(2)
    weights = np.linalg.inv(stated + spread + ridge)
    total = weights.sum(axis=0)
    mean_covariance = np.linalg.inv(total + ridge)
    mean = mean_covariance @ np.einsum("ijk,ik->j", weights, k)
    return CameraLens(mean, spread, mean_covariance)


def _excess(k: np.ndarray, stated: np.ndarray, mean: np.ndarray) -> tuple[np.ndarray, int]:
    """Sum of residual outer products about `mean` minus the stated
    covariances, and its degrees of freedom."""
    r = k - mean
    return np.einsum("ij,ik->jk", r, r) - stated.sum(axis=0) * (len(k) - 1) / len(k), len(k) - 1


def fit_lenses(k: np.ndarray, stated: np.ndarray, labels: np.ndarray,
               prior_images: float) -> dict[str, CameraLens]:
    """Every camera's `CameraLens`, the spread pooled over cameras then shrunk.

    Parameters
    ----------
    k, stated : numpy.ndarray
        (n, 2) measured k and (n, 2, 2) stated covariances.
    labels : numpy.ndarray
        Camera of each row (each camera with at least two rows).
    prior_images : float
        Weight, in images, of the pooled spread in each camera's.
    """
    classes = sorted(set(labels.tolist()))
    own = {c: labels == c for c in classes}
    residuals = np.vstack([k[m] - k[m].mean(axis=0) for m in own.values()])
    pooled = np.cov(residuals, rowvar=False) * (len(residuals) - 1) / max(
        len(residuals) - len(classes), 1)
    for _ in range(_SPREAD_ITERATIONS):
        total, dof = np.zeros((2, 2)), 0
        for m in own.values():
            mean = _lens(k[m], stated[m], pooled).mean
            e, d = _excess(k[m], stated[m], mean)
            total, dof = total + e, dof + d
        pooled = _psd(total / max(dof, 1))
    lenses = {}
    for c, m in own.items():
        first = _lens(k[m], stated[m], pooled)
        e, d = _excess(k[m], stated[m], first.mean)
        spread = _psd((e + prior_images * pooled) / (d + prior_images))
        lenses[c] = _lens(k[m], stated[m], spread)
    return lenses


def curve_scores(k: np.ndarray, stated: np.ndarray, covered: np.ndarray,
                 lenses: Sequence[CameraLens]) -> np.ndarray:
    """The non-conformity score of each row against its own camera's lens.

    Parameters
    ----------
    k, stated : numpy.ndarray
        (n, 2) and (n, 2, 2).
    covered : numpy.ndarray
        (n,) covered radius, half-diagonals; NaN = the whole frame.
    lenses : sequence of CameraLens
        One per row.
    """
    out = np.empty(len(k))
    for i, lens in enumerate(lenses):
        reach = 1.0 if not np.isfinite(covered[i]) else float(np.clip(covered[i], 0.05, 1.0))
        r = _RADIUS_FRACTIONS * reach
        # b_r = r³ (1, r²): the common r³ cancels in the ratio.
        basis = np.column_stack([np.ones_like(r), r**2])
        total = stated[i] + lens.spread + lens.mean_covariance
        variance = np.einsum("ij,jk,ik->i", basis, total, basis)
        difference = basis @ (k[i] - lens.mean)
        out[i] = float(np.max(np.abs(difference) / np.sqrt(np.maximum(variance, 1e-300))))
    return out


@dataclass(frozen=True)
class CurveNovelty:
    """The distortion group's novelty test on every enrolled camera (same
    interface as `openset.GroupNovelty`).

    Attributes
    ----------
    name : str
    lenses : dict
        Camera -> its `CameraLens` (cameras with too few measured references
        are absent: not tested).
    calibration : numpy.ndarray
        Pooled leave-one-out scores of the references.
    reference_rows : numpy.ndarray of int
        Training row of each calibration score.
    scale : float
        Variance factor of the scores (`reference_scale`), at least 1.
    """

    name: str
    lenses: dict[str, CameraLens]
    calibration: np.ndarray
    reference_rows: np.ndarray
    scale: float = 1.0
    parametric: ClassVar[bool] = True

    def scores(self, table: FeatureTable | None, predicted: Sequence[str]) -> np.ndarray:
        """Score of each row against its predicted camera (NaN: k not measured,
        the camera not tested, or no table)."""
        out = np.full(len(predicted), np.nan)
        if table is None or table.k is None:
            return out
        rows = [i for i, label in enumerate(predicted)
                if label in self.lenses and np.isfinite(table.k[i]).all()]
        if rows:
            out[rows] = curve_scores(table.k[rows], table.k_covariance[rows],
                                     table.covered_radius[rows],
                                     [self.lenses[predicted[i]] for i in rows])
        return out

    def p_values(self, values: np.ndarray, predicted: Sequence[str],
                 table: FeatureTable | None = None) -> np.ndarray:
        """p-value of each row under its predicted camera (NaN: untested); the
        stated k come from `table`, whose rows `values` are.

        ``exp(-s² / 2)``, the chi-square (2 degrees of freedom) tail of s²: the
        score is at most the full bivariate Mahalanobis distance, so this is a
        conservative p-value under the random-effects model.  Its validity rests
        on that model, not on ranks: the references' leave-one-out scores
        (`calibration`, `reference_exceedance`) and the known photos' rejection
        rate in the benches are its check.
        """
        return curve_p_values(self.scores(table, predicted), self.scale)

    def reference_exceedance(self, alpha: float) -> float:
        """Share of the references' leave-one-out scores rejected at `alpha`
        (the model's own check: about alpha or below when it holds)."""
        return float(np.mean(curve_p_values(self.calibration, self.scale) <= alpha))


def curve_p_values(scores: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """Chi-square (2 d.o.f.) tail ``exp(-s²/(2 scale))`` of each score (NaN stays NaN)."""
    return np.exp(-np.square(np.asarray(scores, dtype=float)) / (2.0 * scale))


def reference_scale(calibration: np.ndarray) -> float:
    """How much wider the references' leave-one-out scores are than the model
    says: the maximum-likelihood variance factor c of s² / c ~ chi-square(2),
    mean(s²) / 2, never below 1 (the references may widen the model, never
    narrow it).  With 5 references a camera's spread is estimated from 4
    degrees of freedom and the moment estimate clipped at zero is biased low,
    so the model alone rejects the references' own leave-one-out photos too
    often (simulated: 14.6 % at 0.05).  The mean, not a robust median, because
    what must be covered is the tail."""
    if len(calibration) == 0:
        return 1.0
    return max(1.0, float(np.mean(np.square(calibration)) / 2.0))


def fit_curve_novelty(table: FeatureTable, labels: np.ndarray, name: str,
                      min_images: int, prior_images: float) -> CurveNovelty | None:
    """Fit the test on the references whose k was measured.

    Returns
    -------
    CurveNovelty or None
        None when the table carries no stated k or fewer than two cameras have
        `min_images` references with k measured.
    """
    if table.k is None or table.k_covariance is None or table.covered_radius is None:
        return None
    measured = np.isfinite(table.k).all(axis=1)
    names, counts = np.unique(labels[measured], return_counts=True)
    tested = [str(c) for c, n in zip(names, counts, strict=True) if n >= min_images]
    if len(tested) < 2:
        return None
    rows = np.flatnonzero(measured & np.isin(labels, tested))
    k, stated, y = table.k[rows], table.k_covariance[rows], labels[rows]
    covered = table.covered_radius[rows]
    lenses = fit_lenses(k, stated, y, prior_images)
    calibration = np.empty(len(rows))
    for i in range(len(rows)):
        # Leave-one-out all the way: the held-out reference is in neither its
        # camera's mean and spread nor the pooled spread.
        keep = np.arange(len(rows)) != i
        held_out = fit_lenses(k[keep], stated[keep], y[keep], prior_images)[y[i]]
        calibration[i] = curve_scores(k[i:i + 1], stated[i:i + 1], covered[i:i + 1],
                                      [held_out])[0]
    return CurveNovelty(name, lenses, calibration, rows.astype(int),
                        reference_scale(calibration))
