"""Training the camera classifier: one calibrated RBF-kernel SVM per feature group,
fused.  What training produces (and scoring loads) is `camera_model.CameraModel`;
the weighted product rule and the choice of its weights are in `fusion`.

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
independent given the camera. One group's log-likelihood ratio is weighted by
one of `FUSION_WEIGHTS` (a logarithmic opinion pool, Genest & Zidek 1986), the
other's kept at 1, chosen per sub-model on out-of-fold probabilities
(`fusion.choose_weights`): the groups are neither independent nor equally
reliable, and weight 0 falls back to the other group alone where one only adds
errors (on real photos the measured k, whose spread within a camera is 2-3x
its stated uncertainty, against the Kharrazi statistics). One SVM on
the concatenated 36-37 standardised columns (the version before) let the 34 weak
Kharrazi dimensions dominate the RBF distance over the 2-3 strong distortion
ones. Measured figures: bench/results/identify.json (``k_measured`` compares
``all`` with ``distortion`` on the images whose k was measured).

Calibration. The sub-model's posterior (single or fused) is sharpened or
flattened by one temperature fitted on the same out-of-fold posteriors that
choose the fusion weights (`calibration`): with 5-20 references the fold-Platt
probabilities alone are far too flat.

Images lacking a feature group (k unmeasurable, no EXIF focal length) are scored
by a sub-model without that group (`features.scorable_patterns`) rather than by
imputing it: an imputed k is a made-up measurement. Sub-models share their
per-group classifiers, each trained on every image where its group was measured
(the Kharrazi classifier also learns from the images without k).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import sklearn
from sklearn.calibration import CalibratedClassifierCV
from sklearn.metrics import confusion_matrix
from sklearn.model_selection import GridSearchCV, StratifiedKFold, cross_val_predict
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from lensprint.plugin.registry.calibration import (
    apply_temperature,
    fit_temperature,
    reliability_diagram,
)

# The model classes are re-exported here: models pickled before they moved to
# `camera_model` name this module, and must still load.
from lensprint.plugin.registry.camera_model import (
    MODEL_VERSION,
    CameraModel,
    GroupClassifier,
    GroupSummary,
    ModelFormatError,
    Predictions,
    SubModel,
    SubModelSummary,
    class_columns,
    group_names,
)
from lensprint.plugin.registry.distortion_novelty import fit_curve_novelty
from lensprint.plugin.registry.features import FeatureGroup, FeatureTable, scorable_patterns
from lensprint.plugin.registry.fusion import (
    FUSION_MIN_REFERENCES,
    MIN_IMAGES_PER_CLASS,
    choose_weights,
    out_of_fold_score,
    photo_reliability,
)
from lensprint.plugin.registry.openset import (
    DEFAULT_ALPHA,
    MIN_IMAGES_FOR_PROFILE,
    PRIOR_IMAGES,
    fit_open_set,
)

__all__ = [
    "C_GRID", "FUSION_WEIGHTS", "GAMMA_FACTORS", "MAX_CV_FOLDS", "MIN_IMAGES_PER_CLASS",
    "MODEL_VERSION", "CameraModel", "GroupClassifier", "GroupSummary", "ModelFormatError",
    "Predictions", "SubModel", "SubModelSummary", "train_camera_model",
]

MAX_CV_FOLDS = 5
# A small grid keeps the paper's repeated-split protocol fast. Features are
# standardised, so gamma is given relative to sklearn's "scale" (1 / n_features).
# The 34 Kharrazi columns want near-linear kernels (factor 0.01) and larger C: on
# the benchmark (seed 2024) this grid gained 3 points over (0.1, 1, 10) x (1..1e3).
C_GRID = (1.0, 10.0, 100.0, 1000.0, 10000.0)
GAMMA_FACTORS = (0.01, 0.1, 1.0, 10.0)
# Candidate weights of one group's log-likelihood ratio in the fused posterior,
# the other's being 1 (either way round); 1 is the plain product rule, 0 leaves
# that group out. Chosen per sub-model by the
# out-of-fold errors, then log-loss, of the fused prediction (`fusion.choose_weights`).
FUSION_WEIGHTS = (0.0, 0.125, 0.25, 0.5, 0.75, 1.0)
# The distortion group's open-set test (`train_camera_model`).  "curve" (the
# photo's displacement curve against the camera's, standardised by both stated
# uncertainties, `distortion_novelty`) rejects strangers the other groups miss
# (picture only, product path: real 12 -> 40 %, simulated 1 -> 46 %), but on
# real photos it rejects genuine ones well above alpha: known rejected 4.1 ->
# 7.7 %, attributed correctly 97.6 -> 94.0 %, both past the targets
# (bench/results/identify_real_curve.json).  Its parametric p-value assumes the
# stated k uncertainty is the whole error, which curved objects taken as lines
# break (bench/distortion_sfm_errors.py).  So the default stays the columns test
# until that holds on real photos.
DISTORTION_NOVELTIES = ("curve", "columns")
DISTORTION_NOVELTY = "columns"
# Whether fused sub-models weight the distortion group per photo (`train_camera_model`).
PER_PHOTO_WEIGHTING = True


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
        groups=group_names(groups),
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
            order = class_columns(fitted.classes_, classes)
            parts[k][test] = fitted.predict_proba(values[np.ix_(test, cols)])[:, order]
        priors[test] = [np.mean(y[train] == c) for c in classes]
    return parts, [priors] * len(components)


def _calibration_rows(y: np.ndarray) -> np.ndarray:
    """Rows whose camera has `fusion.FUSION_MIN_REFERENCES` (more than
    `MIN_IMAGES_PER_CLASS`) of them: the
    out-of-fold posteriors refit the Platt calibration on every training fold,
    which needs `MIN_IMAGES_PER_CLASS` images of each camera there, and a camera
    with only that many rows (k measured on 2 of its 5 references) leaves one
    in a training fold of two.  Before, one such camera left the whole fused
    sub-model uncalibrated (T = 1, the plain product rule): on realdev (5
    references, 3 splits) 2 of 3 fused sub-models, and the picture's `all`
    ECE rose from 0.124 to 0.200 when the regression fix of session 6 kept
    those sub-models (bench/results/identify_real.json, ``picture``)."""
    names, counts = np.unique(y, return_counts=True)
    return np.isin(y, names[counts >= FUSION_MIN_REFERENCES])


def _within_camera_std(x: np.ndarray, y: np.ndarray) -> float:
    """Pooled within-camera standard deviation of one column."""
    residuals = np.concatenate([x[y == c] - x[y == c].mean() for c in np.unique(y)])
    dof = max(len(residuals) - len(np.unique(y)), 1)
    return float(np.sqrt(np.sum(residuals**2) / dof))


def _train_submodel(
    table: FeatureTable,
    labels: np.ndarray,
    pattern: frozenset[FeatureGroup],
    groups: dict[frozenset[FeatureGroup], GroupClassifier | None],
    seed: int,
    cross_validated_summary: bool,
    per_photo_weighting: bool = True,
) -> SubModel | None:
    blocks = _evidence_blocks(pattern)
    for block in blocks:
        if block not in groups:
            groups[block] = _train_group(table, labels, block, seed)
    components = tuple(groups[b] for b in blocks)
    if any(c is None for c in components):
        return None
    columns, rows = _usable(table, labels, pattern)
    summaries = [c.summary for c in components]  # type: ignore[union-attr]
    # The sub-model names every camera one of its groups knows; a group that
    # does not know a camera (too few references with it measured) is neutral on
    # it (`GroupClassifier.fusion_terms`). Fusion weights and temperature are
    # chosen on the rows every group knows.
    known = set.intersection(*(set(s.classes) for s in summaries))
    rows &= np.isin(labels, sorted(known))
    values, y = table.values[rows], labels[rows]
    trained = tuple(sorted(set(y.tolist())))
    if len(trained) < 2:
        return None
    classes = tuple(sorted(set().union(*(s.classes for s in summaries))))
    x = values[:, list(columns)]
    folds = _cv_folds(y, seed)
    single = len(components) == 1
    cv_confusion = None
    if cross_validated_summary and single:
        only = components[0].summary  # type: ignore[union-attr]
        cv_predicted = cross_val_predict(_svm_pipeline(only.C, only.gamma), x, y, cv=folds)
        matrix = confusion_matrix(y, cv_predicted, labels=list(classes))
        cv_confusion = tuple(tuple(int(v) for v in r) for r in matrix)
    counts = np.array([np.sum(y == c) for c in classes], dtype=float)
    # Out-of-fold posteriors choose the fusion weights and the temperature, on
    # the cameras with enough rows to cross-validate them (`_calibration_rows`);
    # without two such cameras the plain product rule and T = 1 are used.
    weights: tuple[float, ...] = (1.0,) * len(components)
    temperature, reliability = 1.0, None
    fit = _calibration_rows(y)
    rows = rows.copy()
    rows[rows] = fit
    values, y = values[fit], y[fit]
    trained = tuple(sorted(set(y.tolist())))
    oof = (_out_of_fold_probabilities(values, y, trained, components,  # type: ignore[arg-type]
                                      _cv_folds(y, seed), seed)
           if len(trained) >= 2 else None)
    reference_std, spread = None, 0.0
    if (oof is not None and not single and per_photo_weighting
            and table.covered_displacement_std is not None):
        stated = table.covered_displacement_std[rows]
        if np.isfinite(stated).any():
            reference_std = float(np.nanmedian(stated))
            spread = _within_camera_std(values[:, table.groups[FeatureGroup.DISTORTION][0]], y)
    if oof is not None:
        if single:
            fused = oof[0][0] / oof[0][0].sum(axis=1, keepdims=True)
        else:
            weights, fused = choose_weights(*oof, y, trained, FUSION_WEIGHTS)
            if reference_std is not None:
                # Per-photo weighting is kept only where it makes fewer
                # out-of-fold errors (then lower log-loss) on the references
                # themselves. Always on, the picture's `all` accuracy (5 refs,
                # 3 splits) went 91.2 -> 93.5 % on realdev, whose stated k
                # uncertainty tracks the real error, but 80.9 -> 76.4 % on our
                # simulator, whose stated uncertainty is no guide to its error;
                # chosen this way: 91.2 -> 91.6 % real, 80.7 % = 80.7 % simulated.
                factors = [photo_reliability(table.covered_displacement_std[rows],
                                             reference_std, spread)
                           if FeatureGroup.DISTORTION in c.groups else None
                           for c in components]  # type: ignore[union-attr]
                weighted, fused_weighted = choose_weights(*oof, y, trained, FUSION_WEIGHTS,
                                                          factors)
                truth_index = np.array([trained.index(c) for c in y])
                if (out_of_fold_score(fused_weighted, truth_index)
                        < out_of_fold_score(fused, truth_index)):
                    weights, fused = weighted, fused_weighted
                else:
                    reference_std = None
            if cross_validated_summary:
                # Slightly optimistic: the weight was chosen on these same folds.
                predicted = np.asarray(trained)[fused.argmax(axis=1)]
                matrix = confusion_matrix(y, predicted, labels=list(classes))
                cv_confusion = tuple(tuple(int(v) for v in r) for r in matrix)
        truth = np.array([trained.index(c) for c in y])
        temperature = fit_temperature(fused, truth)
        calibrated = apply_temperature(fused, temperature)
        reliability = reliability_diagram(calibrated.max(axis=1),
                                          calibrated.argmax(axis=1) == truth)
    # The fused prior: each camera's enrolled images (the most any group saw),
    # not only those with every group measured, which would count against a
    # camera the very measurements it lacks.
    enrolled = np.array([max(s.n_per_class.get(c, 0) for s in summaries) for c in classes],
                        dtype=float)
    summary = SubModelSummary(
        groups=group_names(pattern),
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
        temperature=temperature,
        reliability=reliability,
        reference_displacement_std=reference_std,
        displacement_spread=spread,
    )
    return SubModel(pattern, columns, components, classes, enrolled / enrolled.sum(),  # type: ignore[arg-type]
                    summary)


def train_camera_model(
    table: FeatureTable,
    labels: Sequence[str],
    seed: int = 0,
    patterns: Sequence[frozenset[FeatureGroup]] | None = None,
    alpha: float = DEFAULT_ALPHA,
    cross_validated_summary: bool = True,
    distortion_novelty: str = DISTORTION_NOVELTY,
    per_photo_weighting: bool = PER_PHOTO_WEIGHTING,
    sessions: Sequence[int] | None = None,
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
    alpha : float
        Level of the open-set test (`openset`): a photo of an enrolled camera is
        rejected as ``unknown_camera`` with probability at most this.
    cross_validated_summary : bool
        Also compute the cross-validated confusion matrix for the summary.
    distortion_novelty : str
        The distortion group's open-set test: ``"curve"`` (the photo's
        displacement curve within its covered radius against the camera's,
        standardised by both uncertainties, `distortion_novelty`) or
        ``"columns"`` (Mahalanobis on the classifier's columns, `openset`).
    per_photo_weighting : bool
        Scale the distortion group's fusion weight on each photo by its own
        stated precision within the covered radius (`fusion.photo_reliability`).
    sessions : sequence of int, optional
        Shooting session of each row (`sessions.shooting_sessions`): the
        open-set calibration leaves out a reference's whole session
        (`openset._left_out`); None = each reference alone.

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
    if sessions is not None and len(sessions) != len(y):
        raise ValueError("sessions: one session per table row is required")
    all_patterns = scorable_patterns(tuple(table.groups))
    wanted = all_patterns if patterns is None else tuple(p for p in all_patterns if p in patterns)
    submodels = []
    groups: dict[frozenset[FeatureGroup], GroupClassifier | None] = {}
    queue, tried = list(wanted), set()
    while queue:
        pattern = queue.pop(0)
        if pattern in tried:
            continue
        tried.add(pattern)
        sub = _train_submodel(table, y, pattern, groups, seed, cross_validated_summary,
                              per_photo_weighting)
        if sub is not None:
            submodels.append(sub)
        else:
            # Its images fall back to the largest smaller pattern (`best_pattern`).
            queue += [p for p in all_patterns if p < pattern]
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
        open_set=fit_open_set(
            table.values, y, novelty_groups(table, distortion_novelty), alpha,
            [fit_curve_novelty(table, y, "distortion", MIN_IMAGES_FOR_PROFILE, PRIOR_IMAGES)
             if distortion_novelty == "curve" and FeatureGroup.DISTORTION in table.groups
             else None],
            None if sessions is None else np.asarray(sessions, dtype=np.int64)),
    )


def novelty_groups(table: FeatureTable, distortion_novelty: str = DISTORTION_NOVELTY
                   ) -> list[tuple[str, tuple[int, ...], int | None]]:
    """The open-set test's column-space feature groups (name, columns,
    dimensions): the distortion group on its standardised columns (and focal
    length) when `distortion_novelty` is ``"columns"`` (``"curve"`` tests it
    by `distortion_novelty.fit_curve_novelty` instead), the Kharrazi group on
    its 34 standardised statistics (see `openset` for why not fewer)."""
    if distortion_novelty not in DISTORTION_NOVELTIES:
        raise ValueError(f"distortion_novelty: one of {DISTORTION_NOVELTIES}")
    out: list[tuple[str, tuple[int, ...], int | None]] = []
    lens = frozenset(g for g in (FeatureGroup.DISTORTION, FeatureGroup.FOCAL) if g in table.groups)
    if FeatureGroup.DISTORTION in lens and distortion_novelty == "columns":
        out.append(("distortion", table.columns_of(lens), None))
    if FeatureGroup.KHARRAZI in table.groups:
        out.append(("kharrazi", table.columns_of(frozenset({FeatureGroup.KHARRAZI})), None))
    return out
