"""The camera classifier: one calibrated RBF-kernel SVM per feature group, fused.

Following Choi et al. 2006 §4 (an SVM on the distortion features) and Kharrazi et
al. 2004 (an SVM on image statistics), each feature group gets its own
``Pipeline(StandardScaler, SVC(rbf))`` with C and gamma chosen by stratified
cross-validated grid search: the *distortion* classifier on k1, k2 (and the EXIF
focal length with zoom profiles), the *Kharrazi* classifier on the 34 statistics.

Probabilities come from ``CalibratedClassifierCV(method="sigmoid",
ensemble=True)``: on each of our own seeded, stratified folds an SVM is trained
on the other folds and Platt-scaled (Platt 1999) on its own fold; the model's
probability is the mean over those fold models.  ``SVC(probability=True)`` would
calibrate with libsvm's internal 5-fold split, which ignores our fold count (it
breaks on cameras with fewer than 5 images) and whose argmax can disagree with
``predict``; here the prediction *is* the argmax of the calibrated
probabilities.  The fold average, rather than one SVM refitted on all images
(``ensemble=False``), keeps probabilities moderate where cameras really overlap
(two cameras with the same k at the same focal length): a single SVM carves the
overlap into confident pieces that then outvote the Kharrazi evidence in the
fusion.  Measured on the line-rich zoom set (bench/identify.py, seed 2024, 10
repeats): ``all`` with zoom profiles 91.1 % -> 93.3 %, wide sets unchanged.

Late fusion. With feature set ``all`` an image with both groups is scored by the
product of the two groups' calibrated probabilities, renormalised (the product
rule of Kittler et al. 1998, "On combining classifiers", IEEE TPAMI 20(3); see
`fusion.product_rule`), which is the exact posterior when the groups are
independent given the camera. The Kharrazi group's log-likelihood ratio is
weighted by one of `FUSION_WEIGHTS` (a logarithmic opinion pool, Genest & Zidek
1986), chosen per sub-model on out-of-fold probabilities: the statistics are
neither independent of k nor well calibrated on 40 images per camera, and weight
0 falls back to distortion alone where the statistics only add errors. One SVM on
the concatenated 36-37 standardised columns (the version before) let the 34 weak
Kharrazi dimensions dominate the RBF distance over the 2-3 strong distortion
ones. Measured figures: bench/results/identify.json (``k_measured`` compares
``all`` with ``distortion`` on the images whose k was measured).

Images lacking a feature group (k unmeasurable, no EXIF focal length) are scored
by a sub-model without that group (`features.scorable_patterns`) rather than by
imputing it: an imputed k is a made-up measurement. Sub-models share their
per-group classifiers, each trained on every image where its group was measured
(the Kharrazi classifier also learns from the images without k).
"""

from __future__ import annotations

import pickle
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import sklearn
from sklearn.calibration import CalibratedClassifierCV
from sklearn.metrics import confusion_matrix
from sklearn.model_selection import GridSearchCV, StratifiedKFold, cross_val_predict
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from lensprint.plugin.registry.features import (
    FeatureGroup,
    FeatureTable,
    best_pattern,
    scorable_patterns,
)
from lensprint.plugin.registry.fusion import PROBABILITY_FLOOR, product_rule
from lensprint.plugin.registry.openset import (
    DEFAULT_ACCEPT_QUANTILE,
    DEFAULT_LOW_CONFIDENCE_THRESHOLD,
    ClassProfile,
    fit_class_profiles,
    low_confidence,
    rejected_as_unknown,
)

# /5: classifier coordinates (registry.stabilise), wider C/gamma grid; /4: weighted
# product (SubModelSummary.weights); /3: one SVM per feature group, product-rule
# fusion; /2: open-set profiles changed (openset.ClassProfile.space).
# Older pickles cannot score.
MODEL_VERSION = "registry-svm-rbf-sigmoid-product/5"
MAX_CV_FOLDS = 5
# Every class needs this many images in a sub-model: calibration needs at least
# two stratified folds, each holding one image of every class.
MIN_IMAGES_PER_CLASS = 2
# A small grid keeps the paper's repeated-split protocol fast. Features are
# standardised, so gamma is given relative to sklearn's "scale" (1 / n_features).
# The 34 Kharrazi columns want near-linear kernels (factor 0.01) and larger C: on
# the benchmark (seed 2024) this grid gained 3 points over (0.1, 1, 10) x (1..1e3).
C_GRID = (1.0, 10.0, 100.0, 1000.0, 10000.0)
GAMMA_FACTORS = (0.01, 0.1, 1.0, 10.0)
# Candidate weights of the Kharrazi group's log-likelihood ratio in the fused
# posterior (the distortion group's weight is 1); 1 is the plain product rule,
# 0 ignores the statistics where k is measured. Chosen per sub-model by the
# out-of-fold errors, then log-loss, of the fused prediction (`_choose_weight`).
FUSION_WEIGHTS = (0.0, 0.125, 0.25, 0.5, 0.75, 1.0)


class ModelFormatError(ValueError):
    """Serialised model bytes of another format or scikit-learn version."""


@dataclass(frozen=True)
class GroupSummary:
    """Training record of one per-group classifier.

    Attributes
    ----------
    groups : tuple of str
        Feature groups it uses (distortion [+ focal], or kharrazi).
    feature_names : tuple of str
    classes : tuple of str
        Classes with >= `MIN_IMAGES_PER_CLASS` images where the groups were measured.
    n_per_class : dict
        Training images per class.
    C, gamma : float
        Chosen SVM hyper-parameters.
    cv_folds : int
    """

    groups: tuple[str, ...]
    feature_names: tuple[str, ...]
    classes: tuple[str, ...]
    n_per_class: dict[str, int]
    C: float
    gamma: float
    cv_folds: int


@dataclass(frozen=True)
class SubModelSummary:
    """Training record of one sub-model.

    Attributes
    ----------
    groups : tuple of str
        Feature groups it uses.
    feature_names : tuple of str
    classes : tuple of str
        Classes it can predict (those every group classifier knows, with >=
        `MIN_IMAGES_PER_CLASS` images having all its groups).
    n_per_class : dict
        Training images per class having all its groups.
    C, gamma : float or None
        SVM hyper-parameters of its single group classifier; None when fused
        (see `components`).
    cv_folds : int
    cv_confusion : tuple of tuple of int or None
        Cross-validated confusion counts of the sub-model's final (fused)
        prediction (rows actual, columns predicted, order of `classes`); None
        when not computed or when a training fold would hold fewer than
        `MIN_IMAGES_PER_CLASS` images of a class.
    fusion : str
        ``"single"`` (one group classifier) or ``"product"`` (weighted product
        rule).
    components : tuple of GroupSummary
        Its group classifiers.
    weights : tuple of float
        Exponent of each component's likelihood ratio in the fused posterior.
    """

    groups: tuple[str, ...]
    feature_names: tuple[str, ...]
    classes: tuple[str, ...]
    n_per_class: dict[str, int]
    C: float | None
    gamma: float | None
    cv_folds: int
    cv_confusion: tuple[tuple[int, ...], ...] | None
    fusion: str = "single"
    components: tuple[GroupSummary, ...] = ()
    weights: tuple[float, ...] = (1.0,)


@dataclass(frozen=True)
class GroupClassifier:
    """A calibrated SVM on one feature group (shared by the sub-models using it).

    Attributes
    ----------
    groups : frozenset of FeatureGroup
    column_index : tuple of int
        Its columns in the `FeatureTable`.
    classifier : CalibratedClassifierCV
    prior : numpy.ndarray
        Training class frequencies, order of ``classifier.classes_``.
    summary : GroupSummary
    """

    groups: frozenset[FeatureGroup]
    column_index: tuple[int, ...]
    classifier: CalibratedClassifierCV
    prior: np.ndarray
    summary: GroupSummary

    def probabilities(self, values: np.ndarray, classes: Sequence[str]) -> np.ndarray:
        """Calibrated probabilities of `classes` (a subset of its own), rows of
        `values` being full table rows."""
        p = self.classifier.predict_proba(values[:, list(self.column_index)])
        own = [str(c) for c in self.classifier.classes_]
        return p[:, [own.index(c) for c in classes]]

    def prior_of(self, classes: Sequence[str]) -> np.ndarray:
        own = [str(c) for c in self.classifier.classes_]
        return self.prior[[own.index(c) for c in classes]]


@dataclass(frozen=True)
class SubModel:
    """A fitted sub-model for one pattern of available feature groups.

    Attributes
    ----------
    pattern : frozenset of FeatureGroup
    column_index : tuple of int
        Columns of all its groups (for the open-set profiles).
    components : tuple of GroupClassifier
        One per evidence group (distortion [+ focal], Kharrazi) in the pattern.
    classes : tuple of str
        Column order of its probabilities and of `profiles`.
    prior : numpy.ndarray
        Class frequencies of its training images (those having all its groups).
    scaler : StandardScaler
        Standardises `column_index` for the open-set profiles.
    profiles : tuple of (ClassProfile or None)
    summary : SubModelSummary
    """

    pattern: frozenset[FeatureGroup]
    column_index: tuple[int, ...]
    components: tuple[GroupClassifier, ...]
    classes: tuple[str, ...]
    prior: np.ndarray
    scaler: StandardScaler
    profiles: tuple[ClassProfile | None, ...]
    summary: SubModelSummary

    def probabilities(self, values: np.ndarray) -> np.ndarray:
        """(n, len(classes)) probabilities of full table rows: the single group
        classifier's (renormalised over `classes`), or the product rule of all."""
        parts = [c.probabilities(values, self.classes) for c in self.components]
        if len(parts) == 1:
            p = parts[0]
            return p / p.sum(axis=1, keepdims=True)
        return product_rule(
            parts, group_priors=[c.prior_of(self.classes) for c in self.components],
            prior=self.prior, weights=self.summary.weights,
        )


@dataclass(frozen=True)
class Predictions:
    """Scores of a batch of images.

    Attributes
    ----------
    classes : tuple of str
        Column order of `probabilities`.
    probabilities : numpy.ndarray
        (n, n_classes) calibrated probabilities; rows of NaN where unscorable.
    predicted : tuple of (str or None)
        Top camera (closed set); None where unscorable.
    top_probability : numpy.ndarray
        NaN where unscorable.
    scorable : numpy.ndarray of bool
        False when no sub-model covers the image's available features.
    unknown : numpy.ndarray of bool
        Open-set rejection (``unknown_camera``).
    distance : numpy.ndarray
        Mahalanobis distance to the predicted camera's profile (NaN if none).
    low_confidence : numpy.ndarray of bool
    groups_used : tuple of (tuple of str or None)
    """

    classes: tuple[str, ...]
    probabilities: np.ndarray
    predicted: tuple[str | None, ...]
    top_probability: np.ndarray
    scorable: np.ndarray
    unknown: np.ndarray
    distance: np.ndarray
    low_confidence: np.ndarray
    groups_used: tuple[tuple[str, ...] | None, ...]


def _group_names(pattern: frozenset[FeatureGroup]) -> tuple[str, ...]:
    return tuple(sorted(g.value for g in pattern))


@dataclass(frozen=True)
class CameraModel:
    """A trained classifier with its sub-models, serialisable with `to_bytes`.

    Attributes
    ----------
    version : str
        `MODEL_VERSION` at training time.
    sklearn_version : str
    feature_names : tuple of str
        Columns of the `FeatureTable` it expects.
    classes : tuple of str
    n_per_class : dict
        Training images per class (all images, any pattern).
    submodels : tuple of SubModel
        Largest pattern first.
    """

    version: str
    sklearn_version: str
    feature_names: tuple[str, ...]
    classes: tuple[str, ...]
    n_per_class: dict[str, int]
    submodels: tuple[SubModel, ...] = field(repr=False)

    @property
    def summary(self) -> tuple[SubModelSummary, ...]:
        """Training summaries of the sub-models."""
        return tuple(s.summary for s in self.submodels)

    def to_bytes(self) -> bytes:
        """Pickle the model (load only bytes this lab wrote: pickle runs code)."""
        return pickle.dumps(self, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def from_bytes(data: bytes) -> CameraModel:
        """Load a model written by `to_bytes`.

        Raises
        ------
        ModelFormatError
            If the bytes are not a `CameraModel` of this `MODEL_VERSION` and
            scikit-learn version (sklearn pickles are not portable across
            versions: retrain instead).
        """
        try:
            model = pickle.loads(data)  # the lab's own stored model
        except Exception as exc:  # a truncated or foreign blob
            raise ModelFormatError(f"data: not a serialised model ({exc})") from exc
        if not isinstance(model, CameraModel):
            raise ModelFormatError("data: not a CameraModel")
        if model.version != MODEL_VERSION or model.sklearn_version != sklearn.__version__:
            raise ModelFormatError(
                f"model {model.version} / scikit-learn {model.sklearn_version} cannot be "
                f"used with {MODEL_VERSION} / scikit-learn {sklearn.__version__}: retrain"
            )
        return model

    def predict(
        self,
        table: FeatureTable,
        low_confidence_threshold: float = DEFAULT_LOW_CONFIDENCE_THRESHOLD,
    ) -> Predictions:
        """Score images.

        Parameters
        ----------
        table : FeatureTable
            Built with the same feature set, names and zoom setting as training.
        low_confidence_threshold : float

        Returns
        -------
        Predictions
        """
        if table.columns != self.feature_names:
            raise ValueError("table: columns differ from the model's feature names")
        n = len(table.values)
        probabilities = np.full((n, len(self.classes)), np.nan)
        unknown = np.zeros(n, dtype=bool)
        distance = np.full(n, np.nan)
        groups_used: list[tuple[str, ...] | None] = [None] * n
        patterns = [s.pattern for s in self.submodels]
        chosen = [best_pattern(table.pattern_of(row), patterns) for row in range(n)]
        for sub in self.submodels:
            rows = np.array([i for i in range(n) if chosen[i] == sub.pattern], dtype=int)
            if rows.size == 0:
                continue
            values = table.values[rows]
            sub_probabilities = sub.probabilities(values)
            full = np.zeros((rows.size, len(self.classes)))
            for j, label in enumerate(sub.classes):
                full[:, self.classes.index(label)] = sub_probabilities[:, j]
            probabilities[rows] = full
            top = np.argmax(sub_probabilities, axis=1)
            x = values[:, list(sub.column_index)]
            rejected, d = rejected_as_unknown(sub.scaler.transform(x), top, sub.profiles)
            unknown[rows] = rejected
            distance[rows] = d
            for i in rows:
                groups_used[i] = _group_names(sub.pattern)
        scorable = np.array([c is not None for c in chosen], dtype=bool)
        top_probability = np.full(n, np.nan)
        predicted: list[str | None] = [None] * n
        if scorable.any():
            top_probability[scorable] = probabilities[scorable].max(axis=1)
            for i in np.flatnonzero(scorable):
                predicted[i] = self.classes[int(np.argmax(probabilities[i]))]
        low = np.zeros(n, dtype=bool)
        low[scorable] = low_confidence(probabilities[scorable], low_confidence_threshold)
        return Predictions(
            classes=self.classes,
            probabilities=probabilities,
            predicted=tuple(predicted),
            top_probability=top_probability,
            scorable=scorable,
            unknown=unknown,
            distance=distance,
            low_confidence=low,
            groups_used=tuple(groups_used),
        )


def _cv_folds(y: np.ndarray, seed: int) -> StratifiedKFold:
    smallest = int(np.min(np.unique(y, return_counts=True)[1]))
    return StratifiedKFold(n_splits=min(MAX_CV_FOLDS, smallest), shuffle=True, random_state=seed)


def _svm_pipeline(c: float = 1.0, gamma: float | str = "scale") -> Pipeline:
    return Pipeline([("scale", StandardScaler()), ("svm", SVC(kernel="rbf", C=c, gamma=gamma))])


def _usable(
    table: FeatureTable, labels: np.ndarray, groups: frozenset[FeatureGroup]
) -> tuple[tuple[int, ...], np.ndarray]:
    """Columns of `groups` and the rows where they are all measured and whose class
    has at least `MIN_IMAGES_PER_CLASS` such rows."""
    columns = table.columns_of(groups)
    rows = np.isfinite(table.values[:, list(columns)]).all(axis=1)
    names, counts = np.unique(labels[rows], return_counts=True)
    rows &= np.isin(labels, names[counts >= MIN_IMAGES_PER_CLASS])
    return columns, rows


def _evidence_blocks(pattern: frozenset[FeatureGroup]) -> tuple[frozenset[FeatureGroup], ...]:
    """The groups fused as independent evidence: distortion with its focal length
    (k depends on it), and the Kharrazi statistics."""
    lens = frozenset(pattern & {FeatureGroup.DISTORTION, FeatureGroup.FOCAL})
    stats = frozenset(pattern & {FeatureGroup.KHARRAZI})
    return tuple(b for b in (lens, stats) if b)


def _fit_svm(x: np.ndarray, y: np.ndarray, seed: int) -> tuple[CalibratedClassifierCV, float,
                                                                float, StratifiedKFold]:
    """Grid-searched, Platt-calibrated RBF SVM."""
    folds = _cv_folds(y, seed)
    n_features = x.shape[1]
    search = GridSearchCV(
        _svm_pipeline(),
        {"svm__C": list(C_GRID), "svm__gamma": [f / n_features for f in GAMMA_FACTORS]},
        cv=folds,
        n_jobs=1,
        refit=False,
    ).fit(x, y)
    c, gamma = search.best_params_["svm__C"], search.best_params_["svm__gamma"]
    calibrated = CalibratedClassifierCV(
        _svm_pipeline(c, gamma), method="sigmoid", cv=folds, ensemble=True
    ).fit(x, y)
    return calibrated, float(c), float(gamma), folds


def _train_group(
    table: FeatureTable, labels: np.ndarray, groups: frozenset[FeatureGroup], seed: int
) -> GroupClassifier | None:
    columns, rows = _usable(table, labels, groups)
    x, y = table.values[np.ix_(rows, columns)], labels[rows]
    if np.unique(y).size < 2:
        return None
    calibrated, c, gamma, folds = _fit_svm(x, y, seed)
    classes = tuple(str(c) for c in calibrated.classes_)
    counts = np.array([np.sum(y == c) for c in calibrated.classes_], dtype=float)
    summary = GroupSummary(
        groups=_group_names(groups),
        feature_names=tuple(table.columns[i] for i in columns),
        classes=classes,
        n_per_class={c: int(n) for c, n in zip(classes, counts, strict=True)},
        C=c,
        gamma=gamma,
        cv_folds=folds.get_n_splits(),
    )
    return GroupClassifier(groups, columns, calibrated, counts / counts.sum(), summary)


def _out_of_fold_probabilities(
    values: np.ndarray,
    y: np.ndarray,
    classes: tuple[str, ...],
    components: Sequence[GroupClassifier],
    folds: StratifiedKFold,
    seed: int,
) -> tuple[list[np.ndarray], list[np.ndarray]] | None:
    """Each group classifier's out-of-fold probabilities of `classes` (its chosen
    C, gamma, re-calibrated on every training fold), and the training-fold priors
    of each row; None when a training fold has fewer than `MIN_IMAGES_PER_CLASS`
    images of a class (calibration could not be cross-validated)."""
    n = len(y)
    parts = [np.zeros((n, len(classes))) for _ in components]
    priors = np.zeros((n, len(classes)))
    for train, test in folds.split(values, y):
        names, counts = np.unique(y[train], return_counts=True)
        if names.size < len(classes) or int(counts.min()) < MIN_IMAGES_PER_CLASS:
            return None
        inner = _cv_folds(y[train], seed)
        for k, component in enumerate(components):
            cols = list(component.column_index)
            fitted = CalibratedClassifierCV(
                _svm_pipeline(component.summary.C, component.summary.gamma),
                method="sigmoid", cv=inner, ensemble=True,
            ).fit(values[np.ix_(train, cols)], y[train])
            own = [str(c) for c in fitted.classes_]
            order = [own.index(c) for c in classes]
            parts[k][test] = fitted.predict_proba(values[np.ix_(test, cols)])[:, order]
        priors[test] = [np.mean(y[train] == c) for c in classes]
    return parts, [priors] * len(components)


def _fuse_rows(parts: list[np.ndarray], priors: list[np.ndarray],
               weights: tuple[float, ...]) -> np.ndarray:
    """`fusion.product_rule` with a prior per row (out-of-fold priors)."""
    log_ratio = [np.log(np.clip(p, PROBABILITY_FLOOR, None))
                 - np.log(np.clip(q, PROBABILITY_FLOOR, None))
                 for p, q in zip(parts, priors, strict=True)]
    log_p = sum(w * r for w, r in zip(weights, log_ratio, strict=True)) + np.log(
        np.clip(priors[0], PROBABILITY_FLOOR, None))
    log_p = log_p - log_p.max(axis=1, keepdims=True)
    fused = np.exp(log_p)
    return fused / fused.sum(axis=1, keepdims=True)


def _choose_weight(
    parts: list[np.ndarray], priors: list[np.ndarray], y: np.ndarray, classes: tuple[str, ...]
) -> tuple[tuple[float, ...], np.ndarray]:
    """Weights (1 for the distortion group, one of `FUSION_WEIGHTS` for the others)
    with the fewest out-of-fold errors of the fused prediction, ties broken by the
    smaller out-of-fold log-loss, and those fused probabilities."""
    truth = np.array([classes.index(c) for c in y])
    best: tuple[tuple[int, float], tuple[float, ...], np.ndarray] | None = None
    for w in FUSION_WEIGHTS:
        weights = (1.0, *([w] * (len(parts) - 1)))
        fused = _fuse_rows(parts, priors, weights)
        errors = int(np.sum(fused.argmax(axis=1) != truth))
        loss = float(-np.mean(np.log(np.clip(fused[np.arange(len(y)), truth],
                                             PROBABILITY_FLOOR, None))))
        if best is None or (errors, loss) < best[0]:
            best = ((errors, loss), weights, fused)
    assert best is not None
    return best[1], best[2]


def _train_submodel(
    table: FeatureTable,
    labels: np.ndarray,
    pattern: frozenset[FeatureGroup],
    groups: dict[frozenset[FeatureGroup], GroupClassifier | None],
    seed: int,
    accept_quantile: float,
    cross_validated_summary: bool,
) -> SubModel | None:
    blocks = _evidence_blocks(pattern)
    for block in blocks:
        if block not in groups:
            groups[block] = _train_group(table, labels, block, seed)
    components = tuple(groups[b] for b in blocks)
    if any(c is None for c in components):
        return None
    columns, rows = _usable(table, labels, pattern)
    known = set.intersection(*(set(c.summary.classes) for c in components))  # type: ignore[union-attr]
    rows &= np.isin(labels, sorted(known))
    values, y = table.values[rows], labels[rows]
    classes = tuple(sorted(set(y.tolist())))
    if len(classes) < 2:
        return None
    x = values[:, list(columns)]
    folds = _cv_folds(y, seed)
    single = len(components) == 1
    cv_confusion = None
    if cross_validated_summary and single:
        only = components[0].summary  # type: ignore[union-attr]
        cv_predicted = cross_val_predict(_svm_pipeline(only.C, only.gamma), x, y, cv=folds)
        matrix = confusion_matrix(y, cv_predicted, labels=list(classes))
        cv_confusion = tuple(tuple(int(v) for v in r) for r in matrix)
    weights: tuple[float, ...] = (1.0,)
    if not single:
        # The Kharrazi weight is chosen on out-of-fold probabilities; without them
        # (a class with too few images) the plain product rule is used.
        weights = (1.0,) * len(components)
        oof = _out_of_fold_probabilities(values, y, classes, components, folds, seed)  # type: ignore[arg-type]
        if oof is not None:
            weights, fused = _choose_weight(*oof, y, classes)
            if cross_validated_summary:
                # Slightly optimistic: the weight was chosen on these same folds.
                predicted = np.asarray(classes)[fused.argmax(axis=1)]
                matrix = confusion_matrix(y, predicted, labels=list(classes))
                cv_confusion = tuple(tuple(int(v) for v in r) for r in matrix)
    scaler = StandardScaler().fit(x)
    # Open-set profiles on the distortion columns (k1, k2 and focal length) when the
    # sub-model has them: see the openset module docstring for the measurement.
    profile_groups = [g for g in (FeatureGroup.DISTORTION, FeatureGroup.FOCAL) if g in pattern]
    profile_columns = tuple(
        columns.index(i) for g in profile_groups for i in table.groups[g]
    ) or None
    profiles = fit_class_profiles(
        scaler.transform(x), y, np.asarray(classes), accept_quantile=accept_quantile,
        seed=seed, profile_columns=profile_columns,
    )
    counts = np.array([np.sum(y == c) for c in classes], dtype=float)
    summary = SubModelSummary(
        groups=_group_names(pattern),
        feature_names=tuple(table.columns[i] for i in columns),
        classes=classes,
        n_per_class={c: int(n) for c, n in zip(classes, counts, strict=True)},
        C=components[0].summary.C if single else None,  # type: ignore[union-attr]
        gamma=components[0].summary.gamma if single else None,  # type: ignore[union-attr]
        cv_folds=folds.get_n_splits(),
        cv_confusion=cv_confusion,
        fusion="single" if single else "product",
        components=tuple(c.summary for c in components),  # type: ignore[union-attr]
        weights=weights,
    )
    return SubModel(pattern, columns, components, classes, counts / counts.sum(),  # type: ignore[arg-type]
                    scaler, profiles, summary)


def train_camera_model(
    table: FeatureTable,
    labels: Sequence[str],
    seed: int = 0,
    patterns: Sequence[frozenset[FeatureGroup]] | None = None,
    accept_quantile: float = DEFAULT_ACCEPT_QUANTILE,
    cross_validated_summary: bool = True,
) -> CameraModel:
    """Train the classifier (and its open-set profiles) on enrollment images.

    Parameters
    ----------
    table : FeatureTable
        Enrollment features.
    labels : sequence of str
        Camera label of each row.
    seed : int
        Seed of the cross-validation folds.
    patterns : sequence of frozenset of FeatureGroup, optional
        Sub-models to train; default every pattern of `features.scorable_patterns`.
        The protocol passes only the patterns its test images need.
    accept_quantile : float
        Open-set threshold quantile (see `openset.fit_class_profile`).
    cross_validated_summary : bool
        Also compute the cross-validated confusion matrix for the summary.

    Returns
    -------
    CameraModel

    Raises
    ------
    ValueError
        If fewer than two cameras have `MIN_IMAGES_PER_CLASS` usable images.
    """
    y = np.asarray([str(label) for label in labels])
    if len(y) != len(table.values):
        raise ValueError("labels: one label per table row is required")
    all_patterns = scorable_patterns(tuple(table.groups))
    wanted = all_patterns if patterns is None else tuple(p for p in all_patterns if p in patterns)
    submodels = []
    groups: dict[frozenset[FeatureGroup], GroupClassifier | None] = {}
    for pattern in wanted:
        sub = _train_submodel(table, y, pattern, groups, seed, accept_quantile,
                              cross_validated_summary)
        if sub is not None:
            submodels.append(sub)
    if not submodels:
        raise ValueError(
            f"labels: need at least two cameras with {MIN_IMAGES_PER_CLASS} or more "
            "images whose features could be measured"
        )
    classes = tuple(sorted(set(y)))
    return CameraModel(
        version=MODEL_VERSION,
        sklearn_version=sklearn.__version__,
        feature_names=table.columns,
        classes=classes,
        n_per_class={c: int(np.sum(y == c)) for c in classes},
        submodels=tuple(sorted(submodels, key=lambda s: -len(s.pattern))),
    )
