"""Open-set rejection: does a photo fit the camera it is attributed to, on every
feature group that was measured?

A closed-set classifier always names one of the enrolled cameras. Here every
measured feature group gets its own novelty test against the *predicted* camera,
calibrated by conformal prediction (Vovk, Gammerman & Shafer 2005, "Algorithmic
learning in a random world", ch. 2 and 4.5; for open-set camera identification
Lorch, Schirrmacher, Maier & Riess 2021): a photo is attributed only when none of
its groups contradicts the predicted camera, otherwise it is ``unknown_camera``
and the reason names the group and its p-value.

Non-conformity of one group. The Mahalanobis distance of the photo to the
predicted camera's mean in the group's standardised columns (distortion: k1, k2
and the focal length with zoom profiles; Kharrazi: all 34 statistics). Each
camera's covariance is its sample covariance shrunk towards the pooled
within-camera covariance of all enrolled cameras, itself a Ledoit-Wolf estimate
(Ledoit & Wolf 2004, "A well-conditioned estimator for large-dimensional
covariance matrices", J. Multivariate Anal. 88(2)), as if `PRIOR_IMAGES` more
images had it: a camera with five shots borrows the spread the others show, and
Ledoit-Wolf keeps 34 dimensions estimable from 25 references.  A projection on
principal components (Pearson 1901) is supported (`fit_group_novelty`'s
``n_dimensions``) but not used: on realdev (leave one camera out, 5 references)
the strangers' median distance over the enrolled cameras' new photos' was 1.98x
in all 34 dimensions, 1.84x on 10 components, 1.3-1.5x on 2-5 components (which
follow the directions that separate the *enrolled* cameras, where a stranger may
well sit between them); on the simulated wide5 cameras no space separated
strangers from known photos at all.

Calibration. Each reference's leave-one-out distance (its camera's mean and
covariance fitted without it) is a non-conformity score of a photo the model did
not see.  With 5-20 references per camera one camera's own scores cannot give a
p-value below 1/(n+1) >= 0.05, so the scores of all enrolled cameras are pooled
(the distances are in units of each camera's own spread, which is what makes them
comparable): a photo's p-value of group g is
``p_g = (1 + #{references with score >= its score}) / (N_g + 1)`` (Vovk et al.,
eq. 2.20 without randomisation, conservative under ties).  The references of
the camera the photo is tested against are scored again with the photo among
them (`GroupNovelty.augmented_p`, full conformal prediction), so that each of
them, like the photo, is scored against n others of its camera rather than
n - 1 (which made the references' scores the larger and the test conservative).

Combining groups. The photo's statistic is the smallest p_g over its measured
groups, and that minimum is calibrated once more on the references' own minima
over the same groups (each reference's p_g ranked among the other references
and the photo, with the rescored references above):
``p = (1 + #{references with min p_g <= the photo's}) / (N + 1)``.  Under
exchangeability of a new photo of an enrolled camera with the references this is
a valid p-value, so ``p <= alpha`` rejects a known camera's photo with
probability at most alpha *whatever the number of groups* (Bonferroni's alpha/G
per group would be as valid but could never reject with 25 pooled references at
alpha = 0.05, since 1/26 > 0.025).  Pooling across cameras makes exchangeability
an assumption about the standardised distances, not a theorem: the bound holds
for a photo of a camera drawn as the references are (marginally over the
enrolled cameras), not for each camera.  On realdev (5 references, all
features, tested against the photo's own camera, 12 splits) the D60, whose
photos come from four scene sequences, is rejected at 7.2 % (13 of 180), the
other cameras at 0-2.4 %, 1.6 % overall: a camera whose references miss one of
its scenes (the D60's gilded ornament sequence) has larger distances than the
pooled references.  A per-camera
(Mondrian) p-value would bound each camera but cannot fall below 1/(n + 1) =
1/6 with 5 references.  The rate is therefore measured (bench/identify_real.py,
``picture.known_rejected_by_camera``).  A reference's calibration score may
leave out its whole shooting session instead of itself alone (``sessions``,
`registry.sessions`: blocked calibration for photos of sessions the references
do not cover); measured and off by default (`training.SESSION_GAP_MINUTES`):
on realdev it changed no product-path verdict on genuine photos.  With
fewer than ``1/alpha - 1`` pooled references no photo can be rejected; the model
says so (`OpenSetTest.can_reject`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np
from sklearn.covariance import LedoitWolf

from lensprint.plugin.registry.features import FeatureTable
from lensprint.plugin.registry.sessions import MIN_REFERENCES_OUTSIDE_SESSION

# Level of the conformal test: a photo of an enrolled camera is rejected with
# probability at most this (see the module docstring for the assumption).
DEFAULT_ALPHA = 0.05
# A camera needs this many references in a group for that group to be tested on
# it (leave-one-out needs two left to form a mean and a spread).
MIN_IMAGES_FOR_PROFILE = 3
# Weight, in images, of the pooled within-camera covariance in each camera's.
PRIOR_IMAGES = 10.0
# Share of alpha given to a parametric group (the distortion curve test) when it
# is tested beside the conformal ones; the rest goes to the conformal part.  Not
# tuned: the conformal Kharrazi test of a registry of 5 cameras x 5 references
# (25 pooled) reaches p = 1/26 = 0.038, and 0.8 * 0.05 = 0.04 keeps that
# attainable; the curve test's p is continuous, so 0.01 costs it little.
PARAMETRIC_SHARE = 0.2
# Top probability below which a prediction is reported as low_confidence. Measured
# on held-out simulated images (bench/identify.py --quick --seed 77, five cameras,
# 16 reference images, all features with zoom profiles): below 0.6 fall 19 % of
# predictions, 54 % of them wrong, against 8 % wrong above (0.5: 11 % flagged,
# 11 % wrong above); 0.6 separates the doubtful answers better.
DEFAULT_LOW_CONFIDENCE_THRESHOLD = 0.6


def _mahalanobis(z: np.ndarray, mean: np.ndarray, precision: np.ndarray) -> np.ndarray:
    d = np.atleast_2d(z) - mean
    return np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", d, precision, d), 0.0))


def _shrunk(z: np.ndarray, pooled: np.ndarray, prior_images: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """Mean and precision of one camera's rows `z`: the sample covariance shrunk
    towards `pooled` as if `prior_images` more images had it."""
    dof = len(z) - 1
    own = np.atleast_2d(np.cov(z, rowvar=False)) if dof > 0 else np.zeros_like(pooled)
    covariance = (dof * own + prior_images * pooled) / (dof + prior_images)
    # A ridge of 1e-6 of the mean variance keeps identical shots invertible.
    ridge = 1e-6 * max(float(np.trace(covariance)) / len(covariance), 1e-12)
    return z.mean(axis=0), np.linalg.inv(covariance + ridge * np.eye(len(covariance)))


def tail_p_values(scores: np.ndarray, calibration: np.ndarray) -> np.ndarray:
    """Conformal p-values ``(1 + #{calibration >= s}) / (len(calibration) + 1)``.

    Parameters
    ----------
    scores : numpy.ndarray
        Non-conformity scores of new photos (larger = stranger).
    calibration : numpy.ndarray
        Scores of the references.
    """
    ordered = np.sort(np.asarray(calibration, dtype=float))
    above = len(ordered) - np.searchsorted(ordered, np.asarray(scores, dtype=float), "left")
    return (1.0 + above) / (len(ordered) + 1.0)


class GroupTest(Protocol):
    """What the combination needs of one group's novelty test (``parametric``:
    its p-value comes from a model, not from the references' ranks)."""

    name: str
    calibration: np.ndarray
    reference_rows: np.ndarray
    parametric: bool

    def p_values(self, values: np.ndarray, predicted: Sequence[str],
                 table: FeatureTable | None = None) -> np.ndarray: ...


@dataclass(frozen=True)
class GroupNovelty:
    """The novelty test of one feature group on every enrolled camera.

    Attributes
    ----------
    name : str
        Group name for reasons (``distortion``, ``kharrazi``).
    column_index : tuple of int
        Its columns in the model's feature table.
    centre, scale : numpy.ndarray
        Standardisation of those columns (over all references).
    components : numpy.ndarray
        (q, n_columns) projection of the standardised columns.
    classes : tuple of str
    means : dict
        Class -> (q,) mean; classes with too few references are absent (not tested).
    precisions : dict
        Class -> (q, q) inverse shrunk covariance.
    calibration : numpy.ndarray
        Pooled leave-one-out scores of all references.
    reference_rows : numpy.ndarray of int
        Training row of each calibration score (to combine groups per reference).
    reference_z : numpy.ndarray
        (N, q) those references in the group's space, order of `reference_rows`:
        a new photo's p-value recomputes their scores with the photo among them
        (`augmented_p`).
    reference_labels : numpy.ndarray of str
        (N,) their cameras.
    reference_pooled : numpy.ndarray
        (N, q, q) the pooled within-camera covariance each calibration score
        was taken with (fitted without that reference's left-out block).
    prior_images : float
        `PRIOR_IMAGES` at fitting.
    reference_sessions : numpy.ndarray of int
        (N,) shooting session of each reference (`sessions`): a reference's
        calibration score leaves out its whole session (`_left_out`); all
        distinct = plain leave-one-out.
    """

    name: str
    column_index: tuple[int, ...]
    centre: np.ndarray
    scale: np.ndarray
    components: np.ndarray
    classes: tuple[str, ...]
    means: dict[str, np.ndarray]
    precisions: dict[str, np.ndarray]
    calibration: np.ndarray
    reference_rows: np.ndarray
    reference_z: np.ndarray
    reference_labels: np.ndarray
    reference_pooled: np.ndarray
    prior_images: float
    reference_sessions: np.ndarray
    parametric: ClassVar[bool] = False

    def project(self, values: np.ndarray) -> np.ndarray:
        """Rows of the full table in this group's space."""
        x = np.atleast_2d(values)[:, list(self.column_index)]
        return ((x - self.centre) / self.scale) @ self.components.T

    def scores(self, values: np.ndarray, predicted: Sequence[str]) -> np.ndarray:
        """Distance of each row to its predicted camera (NaN where the group is not
        measured on the row or not tested on that camera)."""
        z = self.project(values)
        out = np.full(len(z), np.nan)
        for i, label in enumerate(predicted):
            if label in self.means and np.isfinite(z[i]).all():
                out[i] = _mahalanobis(z[i], self.means[label], self.precisions[label])[0]
        return out

    def augmented_p(self, row: np.ndarray, label: str) -> tuple[np.ndarray, float] | None:
        """Full conformal p-values of one photo under camera `label` (Vovk et
        al. 2005, ch. 2: the photo joins the references as one of `label`'s, and
        every one of the N + 1 is scored by the same rule against the N others).

        A reference's calibration score at fitting was taken against n - 1 of
        its camera's references, a new photo's against n: the two were not
        exchangeable (the references' scores were the larger, by the mean's
        and covariance's uncertainty; the p-value was conservative).  Here the
        references of `label` are scored again with the photo among their
        camera's, so each of them, like the photo, has n others.  Their pooled
        covariance is still the one fitted without them and without the photo,
        and the other cameras' scores are kept: the photo would change those
        by one row in N, and refitting N Ledoit-Wolf estimates per photo made
        scoring ~100x slower (1 ms each).  Pooling across cameras stays an
        assumption (module docstring).

        Parameters
        ----------
        row : numpy.ndarray
            One full feature-table row.
        label : str
            The camera it is tested against.

        Returns
        -------
        (numpy.ndarray, float) or None
            Each reference's p-value among the N + 1 (order of
            `reference_rows`) and the photo's; None when the group is not
            measured on the row or not tested on `label`.
        """
        scores = self.augmented_scores(row, label)
        if scores is None:
            return None
        p = _rank_p(scores)
        return p[:-1], float(p[-1])

    def augmented_scores(self, row: np.ndarray, label: str) -> np.ndarray | None:
        """The N + 1 scores of `augmented_p` (the photo's last); None when untested."""
        z = self.project(row)[0]
        if label not in self.means or not np.isfinite(z).all():
            return None
        scores = np.append(self.calibration,
                           _mahalanobis(z, self.means[label], self.precisions[label])[0])
        own = np.flatnonzero(self.reference_labels == label)
        for i in own:
            kept = own[~_left_out(self.reference_sessions, own, i)]
            rest = np.vstack([self.reference_z[kept], z])
            mean, precision = _shrunk(rest, self.reference_pooled[i], self.prior_images)
            scores[i] = _mahalanobis(self.reference_z[i], mean, precision)[0]
        return scores

    def p_values(self, values: np.ndarray, predicted: Sequence[str],
                 table: FeatureTable | None = None) -> np.ndarray:
        """Full conformal p-value (`augmented_p`) of each row under its predicted
        camera (NaN: untested); `table` (the rows' full table) is not needed here."""
        out = np.full(len(values), np.nan)
        for i, label in enumerate(predicted):
            found = self.augmented_p(np.atleast_2d(values)[[i]], label)
            if found is not None:
                out[i] = found[1]
        return out


def _space(x: np.ndarray, n_dimensions: int | None) -> np.ndarray:
    """Leading principal directions of the standardised rows `x` (identity when
    `n_dimensions` is None)."""
    if n_dimensions is None:
        return np.eye(x.shape[1])
    _, singular, vt = np.linalg.svd(x - x.mean(axis=0), full_matrices=False)
    rank = int(np.sum(singular > singular[0] * 1e-10)) if singular.size else 0
    return vt[:max(1, min(n_dimensions, rank))]


def fit_group_novelty(
    values: np.ndarray,
    labels: np.ndarray,
    name: str,
    column_index: tuple[int, ...],
    n_dimensions: int | None = None,
    prior_images: float = PRIOR_IMAGES,
    sessions: np.ndarray | None = None,
) -> GroupNovelty | None:
    """Fit one group's test on the references where the group was measured.

    Parameters
    ----------
    values : numpy.ndarray
        (n, n_columns) full feature-table rows of the references.
    labels : numpy.ndarray
        Camera of each row.
    name : str
    column_index : tuple of int
        The group's columns.
    n_dimensions : int, optional
        Principal components to keep; None = the standardised columns as they are.
    prior_images : float
    sessions : numpy.ndarray of int, optional
        Shooting session of each row (`sessions.shooting_sessions`); None =
        each row its own (leave-one-out calibration).

    Returns
    -------
    GroupNovelty or None
        None when fewer than two cameras have `MIN_IMAGES_FOR_PROFILE` references
        with the group measured (no pooled spread to borrow).
    """
    x_all = values[:, list(column_index)]
    measured = np.isfinite(x_all).all(axis=1)
    names, counts = np.unique(labels[measured], return_counts=True)
    tested = [str(c) for c, n in zip(names, counts, strict=True) if n >= MIN_IMAGES_FOR_PROFILE]
    if len(tested) < 2:
        return None
    rows = np.flatnonzero(measured & np.isin(labels, tested))
    x, y = x_all[rows], labels[rows]
    blocks = (np.arange(len(labels)) if sessions is None else np.asarray(sessions))[rows]
    centre = x.mean(axis=0)
    scale = x.std(axis=0)
    scale[~(scale > 0)] = 1.0
    components = _space((x - centre) / scale, n_dimensions)
    z = ((x - centre) / scale) @ components.T
    pooled = _pooled_within(z, y, tested)
    means, precisions = {}, {}
    for c in tested:
        means[c], precisions[c] = _shrunk(z[y == c], pooled, prior_images)
    calibration, pooled_without = _left_out_scores(z, y, tested, prior_images, blocks)
    return GroupNovelty(name, tuple(column_index), centre, scale, components,
                        tuple(tested), means, precisions, calibration,
                        rows.astype(int), z, y, pooled_without, float(prior_images),
                        blocks.astype(np.int64))


def _left_out(sessions: np.ndarray, own: np.ndarray, i: int) -> np.ndarray:
    """Which of a camera's rows `own` are left out when row `i` is scored: its
    whole shooting session, or `i` alone when the session would leave fewer
    than `sessions.MIN_REFERENCES_OUTSIDE_SESSION` rows to form a mean and a
    spread (a camera enrolled in one session: plain leave-one-out,
    exchangeable only with new photos of that session)."""
    block = sessions[own] == sessions[i]
    if len(own) - block.sum() < MIN_REFERENCES_OUTSIDE_SESSION:
        return own == i
    return block


def _left_out_scores(z: np.ndarray, y: np.ndarray, classes: Sequence[str],
                     prior_images: float, sessions: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Each row's distance to its own camera's rows outside its left-out block
    (`_left_out`: its shooting session; their mean and shrunk covariance), the
    pooled covariance also fitted without the block; and that pooled
    covariance of each row.

    Left out all the way: in 34 dimensions an in-sample pooled covariance
    makes the scored row look closer than a row left out (measured: median 3.5
    against 4.0 for the enrolled cameras' new photos on realdev).
    """
    scores = np.full(len(y), np.nan)
    pooled = np.zeros((len(y), z.shape[1], z.shape[1]))
    for c in classes:
        own = np.flatnonzero(y == c)
        for i in own:
            keep = np.ones(len(y), dtype=bool)
            left = _left_out(sessions, own, i)
            keep[own[left]] = False
            pooled[i] = _pooled_within(z[keep], y[keep], classes)
            mean, precision = _shrunk(z[own[~left]], pooled[i], prior_images)
            scores[i] = _mahalanobis(z[i], mean, precision)[0]
    return scores, pooled


def _rank_p(scores: np.ndarray) -> np.ndarray:
    """Each score's conformal p-value among all of them, itself included:
    ``#{j: s_j >= s_i} / n`` (Vovk et al. 2005, eq. 2.20 without randomisation)."""
    ordered = np.sort(scores)
    return (len(ordered) - np.searchsorted(ordered, scores, "left")) / len(ordered)


def _pooled_within(z: np.ndarray, y: np.ndarray, classes: Sequence[str]) -> np.ndarray:
    """Ledoit-Wolf estimate of the within-camera covariance from the residuals of
    every camera about its own mean (degrees of freedom: rows minus cameras)."""
    residuals = np.vstack([z[y == c] - z[y == c].mean(axis=0) for c in classes])
    pooled = np.atleast_2d(LedoitWolf(assume_centered=True).fit(residuals).covariance_)
    return pooled * len(residuals) / max(len(residuals) - len(classes), 1)


@dataclass(frozen=True)
class OpenSetVerdict:
    """Open-set decisions of a batch of photos.

    Attributes
    ----------
    rejected : numpy.ndarray of bool
        ``unknown_camera``: the combined p-value is at most alpha.
    p_value : numpy.ndarray
        Combined p-value (NaN: no group tested).
    group_p : tuple of dict
        Per photo, group name -> its own p-value (tested groups only).
    reason : tuple of (str or None)
        For rejected photos, the group that rejected it and its p.
    can_reject : numpy.ndarray of bool
        Whether any p-value this photo's tested groups can take could have
        rejected it (False: the test had too few references to reject, or no
        group was tested): an acceptance then says nothing.
    """

    rejected: np.ndarray
    p_value: np.ndarray
    group_p: tuple[dict[str, float], ...]
    reason: tuple[str | None, ...]
    can_reject: np.ndarray


@dataclass(frozen=True)
class OpenSetTest:
    """Per-group novelty tests combined into one p-value.

    The conformal groups (`GroupNovelty`) are combined by the calibrated
    minimum (module docstring).  A parametric group (``parametric`` true:
    `distortion_novelty.CurveNovelty`, whose p-value is continuous) is joined to
    that by a weighted Bonferroni union bound (Holm 1979, Scand. J. Statist.
    6(2), weighted form): with both tested, the conformal part is tested at
    ``alpha * (1 - parametric_share)`` and the parametric groups at ``alpha *
    parametric_share`` together, so a known photo is rejected with probability
    at most alpha; with one kind tested it gets all of alpha.  A conformal
    p-value cannot fall below 1/(N + 1) for N pooled references, which is why
    the share is small: `PARAMETRIC_SHARE`.

    Attributes
    ----------
    groups : tuple of GroupTest
    n_references : int
        Rows of the reference table (the groups' ``reference_rows`` index them).
    alpha : float
    parametric_share : float
    """

    groups: tuple[GroupTest, ...]
    n_references: int
    alpha: float
    parametric_share: float = 0.0

    @property
    def can_reject(self) -> bool:
        """Whether some photo could be rejected: a parametric group, or enough
        references pooled for a conformal p-value to reach alpha."""
        if any(getattr(g, "parametric", False) for g in self.groups):
            return True
        n = len(set().union(*(g.reference_rows.tolist() for g in self.groups)))
        return n > 0 and 1.0 / (n + 1) <= self.alpha

    def evaluate(self, values: np.ndarray, predicted: Sequence[str | None],
                 table: FeatureTable | None = None) -> OpenSetVerdict:
        """Test rows of the full table against their predicted cameras.

        Parameters
        ----------
        values : numpy.ndarray
            (n, n_columns) feature-table rows.
        predicted : sequence of (str or None)
            Predicted camera of each row; None rows are not tested.
        table : FeatureTable, optional
            The rows' table, for tests that read the photo's stated k
            (`distortion_novelty`); without it those are not tested.
        """
        values = np.atleast_2d(values)
        n = len(values)
        labels = [p if p is not None else "" for p in predicted]
        parametric = np.array([bool(getattr(g, "parametric", False)) for g in self.groups],
                              dtype=bool)
        per_group = np.full((n, len(self.groups)), np.nan)
        for g in np.flatnonzero(parametric):
            per_group[:, g] = self.groups[g].p_values(values, labels, table)
        # Per row, conformal group -> its references' p-values with the row
        # among them (`GroupNovelty.augmented_p`).
        references: list[dict[int, np.ndarray]] = [{} for _ in range(n)]
        for g in np.flatnonzero(~parametric):
            for i, label in enumerate(labels):
                found = self.groups[g].augmented_p(values[[i]], label)  # type: ignore[attr-defined]
                if found is not None:
                    references[i][g], per_group[i, g] = found
        p_value = np.full(n, np.nan)
        rejected = np.zeros(n, dtype=bool)
        can_reject = np.zeros(n, dtype=bool)
        group_p, reasons = [], []
        for i in range(n):
            tested = np.flatnonzero(np.isfinite(per_group[i]))
            group_p.append({self.groups[g].name: float(per_group[i, g]) for g in tested})
            reason = None
            tested_conformal = [g for g in tested if not parametric[g]]
            tested_parametric = [g for g in tested if parametric[g]]
            share = (self.parametric_share if tested_conformal and tested_parametric
                     else float(bool(tested_parametric)))
            # (p adjusted to the level alpha, group index) for each part.
            parts: list[tuple[float, int]] = []
            if tested_conformal:
                combined, floor = self._combined(per_group[i, tested_conformal].min(),
                                                 references[i], tested_conformal)
                if np.isfinite(combined):
                    worst = tested_conformal[int(np.argmin(per_group[i, tested_conformal]))]
                    parts.append((combined / (1.0 - share), worst))
                    can_reject[i] |= floor / (1.0 - share) <= self.alpha
            for g in tested_parametric:
                parts.append((per_group[i, g] * len(tested_parametric) / share, g))
                can_reject[i] = True
            if parts:
                adjusted, worst = min(parts)
                p_value[i] = min(adjusted, 1.0)
                rejected[i] = p_value[i] <= self.alpha
                if rejected[i]:
                    name = self.groups[worst].name
                    reason = (f"{name} does not fit {predicted[i]}: "
                              f"p = {per_group[i, worst]:.3g} ({name}), "
                              f"combined p = {p_value[i]:.3g} <= alpha {self.alpha:g}")
            reasons.append(reason)
        return OpenSetVerdict(rejected, p_value, tuple(group_p), tuple(reasons), can_reject)

    def _combined(self, smallest: float, references: dict[int, np.ndarray],
                  tested: Sequence[int]) -> tuple[float, float]:
        """Full conformal p-value of a photo's smallest group p-value: ranked
        among the same minimum of every reference on which all of `tested`
        (indices into `groups`) were tested, each reference's group p-values
        taken with the photo among the references (`references`: group ->
        p-values in the order of its ``reference_rows``), and the smallest
        value it can take."""
        block = np.full((self.n_references, len(tested)), np.nan)
        for k, g in enumerate(tested):
            block[self.groups[g].reference_rows, k] = references[g]
        usable = np.isfinite(block).all(axis=1)
        if not usable.any():
            return float("nan"), float("nan")
        minima = block[usable].min(axis=1)
        return (float((1.0 + np.sum(minima <= smallest)) / (usable.sum() + 1.0)),
                1.0 / (usable.sum() + 1.0))


def fit_open_set(
    values: np.ndarray,
    labels: Sequence[str],
    groups: Sequence[tuple[str, tuple[int, ...], int | None]],
    alpha: float = DEFAULT_ALPHA,
    fitted_tests: Sequence[GroupTest | None] = (),
    sessions: np.ndarray | None = None,
) -> OpenSetTest:
    """Fit the per-group tests and their combination on the references.

    Parameters
    ----------
    values : numpy.ndarray
        (n, n_columns) feature-table rows of the references.
    labels : sequence of str
    groups : sequence of (name, column_index, n_dimensions)
        The feature groups tested by `fit_group_novelty`; n_dimensions None =
        standardised columns as they are.
    alpha : float
        Test level in (0, 1).
    fitted_tests : sequence of GroupTest or None
        Group tests fitted elsewhere on the same rows (e.g.
        `distortion_novelty.fit_curve_novelty`), tested first; None entries
        (a test that could not be fitted) are skipped.
    sessions : numpy.ndarray of int, optional
        Shooting session of each row: a reference's calibration score leaves
        out its whole session (`fit_group_novelty`); None = leave-one-out.

    Returns
    -------
    OpenSetTest
    """
    if not 0 < alpha < 1:
        raise ValueError("alpha: must be in (0, 1)")
    y = np.asarray([str(c) for c in labels])
    fitted = [g for g in fitted_tests if g is not None]
    fitted += [g for g in (fit_group_novelty(values, y, *spec, sessions=sessions)
                                  for spec in groups)
               if g is not None]
    return OpenSetTest(tuple(fitted), len(y), alpha, PARAMETRIC_SHARE)


def low_confidence(
    probabilities: np.ndarray, threshold: float = DEFAULT_LOW_CONFIDENCE_THRESHOLD
) -> np.ndarray:
    """Whether the top calibrated probability of each row is below `threshold`."""
    return np.max(np.atleast_2d(probabilities), axis=1) < threshold
