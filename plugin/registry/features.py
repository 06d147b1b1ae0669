"""Feature matrices for the camera classifier, from per-image measurements.

Feature sets (SPEC §2 ``--features``): ``distortion`` = (k1, k2) as in Choi et
al. 2006 §4, plus the EXIF focal length when zoom profiles are on (distortion
depends on focal length, and focal length, unlike a zoom interval, means the same
thing for every camera); ``kharrazi`` = the 34 statistics of Kharrazi et al. 2004;
``all`` = both.  Both enter in the classifier coordinates of
`stabilise` (k1, k2 as relative displacements at two radii of their posterior
under the lens prior, so that a curve extrapolated beyond the lines is not
carried as a measurement; scale statistics as logarithms).

Beside the values a table carries what the measurement says of its own
reliability, for a fusion to weight by: the posterior standard deviation of
each distortion column (`FeatureTable.column_std`) and, per photo, the stated
uncertainty of the displacement within the radius its lines cover
(`FeatureTable.covered_displacement_std`, half-diagonals).

Columns come in groups that are present or absent together: an image whose k
could not be measured lacks the ``distortion`` group, one without EXIF focal
length lacks ``focal``. Absent values stay NaN — never imputed, because a filled
in k would be a made-up measurement (SPEC §3).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

from lensprint.plugin.registry.stabilise import (
    DISPLACEMENT_COLUMNS,
    covered_displacement_std,
    displacement_coordinates,
    kharrazi_columns,
    measurement_covariance,
    stabilised_kharrazi,
)

FOCAL_COLUMNS = ("focal_length_mm",)


class FeatureSet(str, Enum):
    """The ``--features`` choices."""

    DISTORTION = "distortion"
    KHARRAZI = "kharrazi"
    ALL = "all"


class FeatureGroup(str, Enum):
    """Columns that are measured or missing together."""

    DISTORTION = "distortion"
    FOCAL = "focal"
    KHARRAZI = "kharrazi"


@dataclass(frozen=True)
class ImageMeasurement:
    """What the worker measured on one image, as the registry needs it.

    Attributes
    ----------
    k1, k2 : float or None
        Radial distortion (SPEC §1), None when unmeasurable.
    k1_std, k2_std : float or None
        Their standard errors.
    focal_length_mm : float or None
        EXIF FocalLength.
    kharrazi : mapping of str to float, or None
        The Kharrazi features by name; None when the image could not be decoded.
    k1_k2_correlation : float or None
        Correlation of the k1 and k2 errors (None: not stated, taken as 0).
    covered_radius : float or None
        Largest radius the lines reach, half-diagonals (the estimator's
        ``max_radius``); None when not stated.
    """

    k1: float | None = None
    k2: float | None = None
    k1_std: float | None = None
    k2_std: float | None = None
    focal_length_mm: float | None = None
    kharrazi: Mapping[str, float] | None = None
    k1_k2_correlation: float | None = None
    covered_radius: float | None = None

    @property
    def has_distortion(self) -> bool:
        return (
            self.k1 is not None
            and self.k2 is not None
            and bool(np.isfinite(self.k1) and np.isfinite(self.k2))
        )


@dataclass(frozen=True)
class FeatureTable:
    """A feature matrix with named columns in groups.

    Attributes
    ----------
    values : numpy.ndarray
        (n_images, n_columns), NaN where a group is missing.
    columns : tuple of str
        Column names.
    groups : dict
        Group to the column indices it occupies, in column order.
    column_std : numpy.ndarray or None
        (n_images, n_columns) one-sigma uncertainty of each value where the
        measurement states one (the distortion columns, posterior standard
        deviation; 0 for k stated without uncertainty), NaN elsewhere.
    covered_displacement_std : numpy.ndarray or None
        (n_images,) stated uncertainty of the displacement within the covered
        radius (`stabilise.covered_displacement_std`, half-diagonals), NaN where
        k was not measured or no uncertainty was stated: the distortion group's
        reliability on each photo.
    k : numpy.ndarray or None
        (n_images, 2) the measured (k1, k2) as stated, before any prior (NaN
        where not measured): what the distortion novelty test compares.
    k_covariance : numpy.ndarray or None
        (n_images, 2, 2) their stated covariance (zeros when no std is stated,
        NaN where k was not measured).
    covered_radius : numpy.ndarray or None
        (n_images,) largest radius the photo's lines reach, half-diagonals (NaN:
        not stated).
    """

    values: np.ndarray
    columns: tuple[str, ...]
    groups: Mapping[FeatureGroup, tuple[int, ...]]
    column_std: np.ndarray | None = None
    covered_displacement_std: np.ndarray | None = None
    k: np.ndarray | None = None
    k_covariance: np.ndarray | None = None
    covered_radius: np.ndarray | None = None

    def available(self) -> np.ndarray:
        """(n_images, n_groups) booleans: group present (all its values finite),
        in the order of `groups`."""
        return np.column_stack(
            [np.isfinite(self.values[:, list(idx)]).all(axis=1) for idx in self.groups.values()]
        )

    def pattern_of(self, row: int) -> frozenset[FeatureGroup]:
        """The groups present in one row."""
        return frozenset(
            group
            for group, idx in self.groups.items()
            if np.isfinite(self.values[row, list(idx)]).all()
        )

    def columns_of(self, pattern: frozenset[FeatureGroup]) -> tuple[int, ...]:
        """Column indices of the groups in `pattern`, in table order."""
        return tuple(sorted(i for g in pattern for i in self.groups[g]))

    def rows(self, index: np.ndarray | Sequence[int]) -> FeatureTable:
        """A table of a subset of rows."""
        index = np.asarray(index, dtype=int)

        def pick(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[index]

        return FeatureTable(
            self.values[index], self.columns, self.groups, pick(self.column_std),
            pick(self.covered_displacement_std), pick(self.k), pick(self.k_covariance),
            pick(self.covered_radius))


def default_kharrazi_names() -> tuple[str, ...]:
    """The worker's Kharrazi feature names, in its column order.

    Imported on call so this module does not depend on the worker at import time.
    """
    from lensprint.worker.analysis.kharrazi import FEATURE_NAMES

    return tuple(FEATURE_NAMES)


def feature_groups(feature_set: FeatureSet | str, zoom_profiles: bool) -> tuple[FeatureGroup, ...]:
    """Groups used by a feature set, in column order."""
    feature_set = FeatureSet(feature_set)
    groups: list[FeatureGroup] = []
    if feature_set in (FeatureSet.DISTORTION, FeatureSet.ALL):
        groups.append(FeatureGroup.DISTORTION)
        if zoom_profiles:
            groups.append(FeatureGroup.FOCAL)
    if feature_set in (FeatureSet.KHARRAZI, FeatureSet.ALL):
        groups.append(FeatureGroup.KHARRAZI)
    return tuple(groups)


def build_feature_table(
    measurements: Sequence[ImageMeasurement],
    feature_set: FeatureSet | str,
    kharrazi_names: Sequence[str] | None = None,
    zoom_profiles: bool = False,
) -> FeatureTable:
    """Assemble the feature matrix of a feature set.

    Parameters
    ----------
    measurements : sequence of ImageMeasurement
    feature_set : FeatureSet or str
        ``distortion``, ``kharrazi`` or ``all``.
    kharrazi_names : sequence of str, optional
        Kharrazi feature names in column order; required when the set uses them
        (normally `default_kharrazi_names()`).
    zoom_profiles : bool
        Add the EXIF focal length next to k1, k2.

    Returns
    -------
    FeatureTable

    Raises
    ------
    ValueError
        If `kharrazi_names` is needed but missing.
    """
    groups = feature_groups(feature_set, zoom_profiles)
    if FeatureGroup.KHARRAZI in groups and not kharrazi_names:
        raise ValueError("kharrazi_names: required for feature set using Kharrazi features")
    columns: list[str] = []
    group_index: dict[FeatureGroup, tuple[int, ...]] = {}
    for group in groups:
        names = {
            FeatureGroup.DISTORTION: DISPLACEMENT_COLUMNS,
            FeatureGroup.FOCAL: FOCAL_COLUMNS,
            FeatureGroup.KHARRAZI: kharrazi_columns(kharrazi_names or ()),
        }[group]
        group_index[group] = tuple(range(len(columns), len(columns) + len(names)))
        columns.extend(names)
    values = np.full((len(measurements), len(columns)), np.nan)
    column_std = np.full_like(values, np.nan)
    covered_std = np.full(len(measurements), np.nan)
    k = np.full((len(measurements), 2), np.nan)
    k_covariance = np.full((len(measurements), 2, 2), np.nan)
    covered_radius = np.full(len(measurements), np.nan)
    for row, m in enumerate(measurements):
        if FeatureGroup.DISTORTION in group_index and m.has_distortion:
            covariance = measurement_covariance(m.k1_std, m.k2_std, m.k1_k2_correlation)
            cols = list(group_index[FeatureGroup.DISTORTION])
            values[row, cols], column_std[row, cols] = displacement_coordinates(
                m.k1, m.k2, covariance)
            covered_std[row] = covered_displacement_std(covariance, m.covered_radius)
            k[row] = (m.k1, m.k2)
            k_covariance[row] = np.zeros((2, 2)) if covariance is None else covariance
            if m.covered_radius is not None:
                covered_radius[row] = m.covered_radius
        if FeatureGroup.FOCAL in group_index and m.focal_length_mm is not None:
            values[row, group_index[FeatureGroup.FOCAL][0]] = m.focal_length_mm
        if FeatureGroup.KHARRAZI in group_index and m.kharrazi is not None:
            # A partly missing Kharrazi vector stays NaN and marks the group absent.
            values[row, list(group_index[FeatureGroup.KHARRAZI])] = stabilised_kharrazi(
                m.kharrazi, kharrazi_names or ()
            )
    return FeatureTable(values=values, columns=tuple(columns), groups=group_index,
                        column_std=column_std, covered_displacement_std=covered_std,
                        k=k, k_covariance=k_covariance, covered_radius=covered_radius)


def scorable_patterns(groups: Sequence[FeatureGroup]) -> tuple[frozenset[FeatureGroup], ...]:
    """Group subsets a classifier is trained on, full set first.

    A subset must hold image evidence (distortion or Kharrazi): focal length alone
    is EXIF, not evidence, and it is only meaningful next to k, so it is dropped
    together with distortion.
    """
    full = frozenset(groups)
    patterns = [full]
    if FeatureGroup.FOCAL in full:
        patterns.append(full - {FeatureGroup.FOCAL})
    if FeatureGroup.DISTORTION in full and FeatureGroup.KHARRAZI in full:
        patterns.append(frozenset({FeatureGroup.KHARRAZI}))
    return tuple(patterns)


def best_pattern(
    available: frozenset[FeatureGroup], patterns: Sequence[frozenset[FeatureGroup]]
) -> frozenset[FeatureGroup] | None:
    """The largest trained pattern whose groups are all available, or None."""
    usable = [p for p in patterns if p <= available]
    return max(usable, key=len) if usable else None
