"""The fitted camera model: per-group calibrated SVMs, their sub-models, scoring
and serialisation.

Training lives in `classifier` (Choi et al. 2006 and Kharrazi et al. 2004: one
calibrated RBF SVM per feature group, fused by the product rule of `fusion`);
this module is what training produces and scoring loads.  A `CameraModel` holds
one `SubModel` per pattern of available feature groups (an image whose k could
not be measured is scored by the sub-model without distortion), each with its
`GroupClassifier` components; the model's `openset.OpenSetTest` decides
``unknown_camera`` per measured feature group against the predicted camera.

Models are stored as pickles with `MODEL_VERSION`; scoring refuses other
versions and other scikit-learn versions (`CameraModel.from_bytes`).
"""

from __future__ import annotations

import pickle
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import sklearn
from sklearn.calibration import CalibratedClassifierCV

from lensprint.plugin.registry.calibration import apply_temperature
from lensprint.plugin.registry.features import FeatureGroup, FeatureTable, best_pattern
from lensprint.plugin.registry.fusion import (
    FUSION_MIN_REFERENCES,
    photo_reliability,
    product_rule,
)
from lensprint.plugin.registry.openset import (
    DEFAULT_LOW_CONFIDENCE_THRESHOLD,
    OpenSetTest,
    low_confidence,
)

# /12: OpenSetTest keeps the number of reference rows (n_references) instead of
# each reference's p-value against the others (reference_p), unread since /9's
# full conformal p-values; same verdicts.
# /11: a group is neutral in the fused posterior on a camera it has fewer than
# fusion.FUSION_MIN_REFERENCES references of (fitted on, never checked out of fold).
# /10: the conformal calibration can leave out each reference's shooting session
# (openset.GroupNovelty.reference_sessions, registry.sessions).
# /9: full conformal open-set p-values (openset.GroupNovelty.augmented_p: the
# tested camera's references rescored with the photo among them).
# /8: fusion weights and temperature fitted on the cameras with enough rows to
# cross-validate them (classifier._calibration_rows), not left at T = 1.
# /7: the distortion group's open-set test reads the photo's own stated k
# uncertainty (distortion_novelty.CurveNovelty), joined by a weighted union
# bound; a group classifier is neutral on a camera it does not know.
# /6: per-group conformal open-set test (openset.OpenSetTest) replaces the
# sub-models' distortion profiles; posterior temperature (calibration).
# /5: classifier coordinates (registry.stabilise), wider C/gamma grid; /4: weighted
# product (SubModelSummary.weights); /3: one SVM per feature group, product-rule
# fusion; /2: open-set profiles changed (openset.ClassProfile.space).
# Older pickles cannot score.
MODEL_VERSION = "registry-svm-rbf-sigmoid-product/12"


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
        Classes it can predict: those any of its group classifiers knows (a
        group classifier is neutral on a class it does not know,
        `GroupClassifier.fusion_terms`).
    n_per_class : dict
        Training images per class having all its groups (the fusion weights and
        temperature are chosen on those of the classes every group knows).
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
    temperature : float
        Temperature applied to the (fused) posterior (`calibration`).
    reliability : dict or None
        `calibration.reliability_diagram` of the out-of-fold top probabilities
        after the temperature (slightly optimistic: T was fitted on them); None
        when no out-of-fold posteriors could be computed.
    reference_displacement_std : float or None
        The references' median stated displacement uncertainty within the
        covered radius: each photo's distortion weight is scaled by its own
        precision relative to it (`fusion.photo_reliability`); None = no
        per-photo weighting.
    displacement_spread : float
        The references' pooled within-camera standard deviation of the
        displacement at r = 1 (`fusion.photo_reliability`).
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
    temperature: float = 1.0
    reliability: dict | None = None
    reference_displacement_std: float | None = None
    displacement_spread: float = 0.0


def class_columns(fitted_classes: Sequence, classes: Sequence[str]) -> list[int]:
    """Column of each of `classes` in the output of an estimator whose
    ``classes_`` are `fitted_classes` (each of `classes` must be among them)."""
    own = [str(c) for c in fitted_classes]
    return [own.index(c) for c in classes]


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
        return p[:, class_columns(self.classifier.classes_, classes)]

    def prior_of(self, classes: Sequence[str]) -> np.ndarray:
        return self.prior[class_columns(self.classifier.classes_, classes)]

    def fusion_terms(self, values: np.ndarray, classes: Sequence[str]
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Posterior and prior of `classes` for the product rule, neutral on the
        classes this classifier was not trained on or trained on with fewer
        than `fusion.FUSION_MIN_REFERENCES` references.

        A camera with fewer than `FUSION_MIN_REFERENCES` references where this
        group was measured (k measured on 1 of 10 Redmi 4 photos, or on 2 of 5
        Canon A10 references: fitted on 2 points, outside the out-of-fold rows
        that chose the fusion weights) gets the likelihood ratio 1: the prior-weighted mean of the known cameras'
        ratios, so this group neither favours nor excludes it, and the other
        groups decide between it and the rest.  On the known classes both are
        renormalised to sum to 1 (the ratio's mean is then 1); with every class
        known that changes nothing, the product rule renormalising anyway.

        Returns
        -------
        posterior, prior : numpy.ndarray
            (n, len(classes)) each; 1 in both on the unknown classes.
        """
        own = {str(c) for c in self.classifier.classes_
               if self.summary.n_per_class.get(str(c), 0) >= FUSION_MIN_REFERENCES}
        known = [j for j, c in enumerate(classes) if c in own]
        n = len(values)
        posterior = np.ones((n, len(classes)))
        prior = np.ones((n, len(classes)))
        if known:
            names = [classes[j] for j in known]
            p = self.probabilities(values, names)
            posterior[:, known] = p / np.clip(p.sum(axis=1, keepdims=True), 1e-300, None)
            q = self.prior_of(names)
            prior[:, known] = q / q.sum()
        return posterior, prior


@dataclass(frozen=True)
class SubModel:
    """A fitted sub-model for one pattern of available feature groups.

    Attributes
    ----------
    pattern : frozenset of FeatureGroup
    column_index : tuple of int
        Columns of all its groups.
    components : tuple of GroupClassifier
        One per evidence group (distortion [+ focal], Kharrazi) in the pattern.
    classes : tuple of str
        Column order of its probabilities and of `profiles`.
    prior : numpy.ndarray
        Class frequencies of the enrolled images (per class, the most images any
        of its group classifiers was trained on).
    summary : SubModelSummary
    """

    pattern: frozenset[FeatureGroup]
    column_index: tuple[int, ...]
    components: tuple[GroupClassifier, ...]
    classes: tuple[str, ...]
    prior: np.ndarray
    summary: SubModelSummary

    def probabilities(self, values: np.ndarray,
                      displacement_std: np.ndarray | None = None) -> np.ndarray:
        """(n, len(classes)) calibrated probabilities of full table rows
        (`displacement_std`: the rows' `FeatureTable.covered_displacement_std`)."""
        return apply_temperature(self.uncalibrated(values, displacement_std),
                                 self.summary.temperature)

    def uncalibrated(self, values: np.ndarray,
                     displacement_std: np.ndarray | None = None) -> np.ndarray:
        """The posterior before the temperature: the single group classifier's
        (renormalised over `classes`), or the weighted product rule of all, the
        distortion group's weight scaled per photo by its own stated precision
        when the sub-model was trained so and `displacement_std` is given."""
        if len(self.components) == 1:
            p = self.components[0].probabilities(values, self.classes)
            return p / p.sum(axis=1, keepdims=True)
        terms = [c.fusion_terms(values, self.classes) for c in self.components]
        weights: list = list(self.summary.weights)
        if displacement_std is not None and self.summary.reference_displacement_std:
            factor = photo_reliability(displacement_std,
                                       self.summary.reference_displacement_std,
                                       self.summary.displacement_spread)
            weights = [w * factor if FeatureGroup.DISTORTION in c.groups else w
                       for w, c in zip(weights, self.components, strict=True)]
        return product_rule(
            [t[0] for t in terms], group_priors=[t[1] for t in terms],
            prior=self.prior, weights=weights,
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
    open_set_p : numpy.ndarray
        Combined conformal p-value of the predicted camera (NaN: not tested).
    group_p : tuple of dict
        Per image, feature group -> its conformal p-value under the predicted camera.
    open_set_reason : tuple of (str or None)
        Why a rejected image was rejected (the group and its p-value).
    open_set_can_reject : numpy.ndarray of bool
        Whether the open-set test could have rejected the image at all (False:
        too few references for its tested groups; an acceptance says nothing).
    low_confidence : numpy.ndarray of bool
    groups_used : tuple of (tuple of str or None)
    """

    classes: tuple[str, ...]
    probabilities: np.ndarray
    predicted: tuple[str | None, ...]
    top_probability: np.ndarray
    scorable: np.ndarray
    unknown: np.ndarray
    open_set_p: np.ndarray
    group_p: tuple[dict[str, float], ...]
    open_set_reason: tuple[str | None, ...]
    low_confidence: np.ndarray
    groups_used: tuple[tuple[str, ...] | None, ...]
    open_set_can_reject: np.ndarray | None = None


def group_names(pattern: frozenset[FeatureGroup]) -> tuple[str, ...]:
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
    open_set : OpenSetTest
        Conformal novelty tests of every feature group.
    """

    version: str
    sklearn_version: str
    feature_names: tuple[str, ...]
    classes: tuple[str, ...]
    n_per_class: dict[str, int]
    submodels: tuple[SubModel, ...] = field(repr=False)
    open_set: OpenSetTest = field(repr=False)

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
                f"used with {MODEL_VERSION} / scikit-learn {sklearn.__version__}: "
                "re-enroll or retrain"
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
        groups_used: list[tuple[str, ...] | None] = [None] * n
        patterns = [s.pattern for s in self.submodels]
        chosen = [best_pattern(table.pattern_of(row), patterns) for row in range(n)]
        for sub in self.submodels:
            rows = np.array([i for i in range(n) if chosen[i] == sub.pattern], dtype=int)
            if rows.size == 0:
                continue
            values = table.values[rows]
            stated = (None if table.covered_displacement_std is None
                      else table.covered_displacement_std[rows])
            sub_probabilities = sub.probabilities(values, stated)
            full = np.zeros((rows.size, len(self.classes)))
            for j, label in enumerate(sub.classes):
                full[:, self.classes.index(label)] = sub_probabilities[:, j]
            probabilities[rows] = full
            for i in rows:
                groups_used[i] = group_names(sub.pattern)
        scorable = np.array([c is not None for c in chosen], dtype=bool)
        top_probability = np.full(n, np.nan)
        predicted: list[str | None] = [None] * n
        if scorable.any():
            top_probability[scorable] = probabilities[scorable].max(axis=1)
            for i in np.flatnonzero(scorable):
                predicted[i] = self.classes[int(np.argmax(probabilities[i]))]
        low = np.zeros(n, dtype=bool)
        low[scorable] = low_confidence(probabilities[scorable], low_confidence_threshold)
        verdict = self.open_set.evaluate(table.values, predicted, table)
        return Predictions(
            classes=self.classes,
            probabilities=probabilities,
            predicted=tuple(predicted),
            top_probability=top_probability,
            scorable=scorable,
            unknown=verdict.rejected & scorable,
            open_set_p=verdict.p_value,
            group_p=verdict.group_p,
            open_set_reason=verdict.reason,
            low_confidence=low,
            groups_used=tuple(groups_used),
            open_set_can_reject=verdict.can_reject & scorable,
        )
