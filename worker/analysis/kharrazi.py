"""The 34 image statistics of Kharrazi, Sencar and Memon for source-camera identification.

M. Kharrazi, H. T. Sencar, N. Memon, "Blind source camera identification",
Proc. ICIP 2004, pp. 709-712, doi:10.1109/ICIP.2004.1418853, Table 1: 21 colour
features (:mod:`lensprint.worker.analysis.color_features`) and 13 image quality
measures between the image and a denoised copy
(:mod:`lensprint.worker.analysis.iqm_features`).

The order of :data:`FEATURE_NAMES` is part of :data:`KHARRAZI_VERSION`: the
classifier is trained on vectors in that order, so a change of order, of a
definition or of a constant means a new version string.

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> image = rng.integers(0, 256, (64, 64, 3), dtype=np.uint8)
>>> features = compute_kharrazi(image)
>>> features.as_vector().shape
(34,)
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import cv2
import numpy as np

from lensprint.worker.analysis.color_features import (
    channel_means_level,
    channel_pair_correlations,
    energy_ratios,
    haar_detail_mean_abs_level,
    neighbour_distribution_centroid_level,
)
from lensprint.worker.analysis.errors import AnalysisError
from lensprint.worker.analysis.iqm_features import (
    BLOCK_SIZE_PX,
    ImageQualityMeasures,
    compute_image_quality_measures,
)
from lensprint.worker.analysis.versions import KHARRAZI_VERSION as KHARRAZI_VERSION

#: Smallest side accepted: one block of the block-spectral measures, the
#: largest support among the 34 features.
MIN_SIDE_PX = BLOCK_SIZE_PX

#: The 34 feature names in their fixed, versioned order (colour features of
#: Table 1 first, then the image quality measures prefixed ``iqm_``).
FEATURE_NAMES: tuple[str, ...] = (
    "red_mean_level",
    "green_mean_level",
    "blue_mean_level",
    "red_green_correlation",
    "red_blue_correlation",
    "green_blue_correlation",
    "red_neighbour_centroid_level",
    "green_neighbour_centroid_level",
    "blue_neighbour_centroid_level",
    "green_blue_energy_ratio",
    "green_red_energy_ratio",
    "blue_red_energy_ratio",
    "red_wavelet_horizontal_mean_abs_level",
    "red_wavelet_vertical_mean_abs_level",
    "red_wavelet_diagonal_mean_abs_level",
    "green_wavelet_horizontal_mean_abs_level",
    "green_wavelet_vertical_mean_abs_level",
    "green_wavelet_diagonal_mean_abs_level",
    "blue_wavelet_horizontal_mean_abs_level",
    "blue_wavelet_vertical_mean_abs_level",
    "blue_wavelet_diagonal_mean_abs_level",
    "iqm_mean_absolute_error_level",
    "iqm_mean_square_error_level2",
    "iqm_modified_infinity_norm_level",
    "iqm_normalised_cross_correlation",
    "iqm_czekanowski_correlation",
    "iqm_spectral_magnitude_error_level2",
    "iqm_spectral_phase_error_rad2",
    "iqm_spectral_phase_magnitude_error",
    "iqm_block_spectral_magnitude_error_level2",
    "iqm_block_spectral_phase_error_rad2",
    "iqm_block_spectral_phase_magnitude_error",
    "iqm_hvs_normalised_absolute_error",
    "iqm_hvs_normalised_mean_square_error",
)


@dataclass(frozen=True)
class KharraziFeatures:
    """The 34 Kharrazi et al. features of one image.

    Fields are the names in :data:`FEATURE_NAMES`, in that order (levels are
    8-bit grey levels, ``_level2`` their square, ``_rad2`` squared radians;
    ratios and correlations have no unit).  ``greyscale`` is not a feature and
    is left out of :meth:`as_vector` and :meth:`to_json`: it is True when the
    input was a 2-D array or its three channels were identical, in which case
    each per-channel feature repeats the grey channel's value, the correlations
    are 1 and the energy ratios 1 (the classifier may treat such images
    apart).  Every value is finite.
    """

    red_mean_level: float
    green_mean_level: float
    blue_mean_level: float
    red_green_correlation: float
    red_blue_correlation: float
    green_blue_correlation: float
    red_neighbour_centroid_level: float
    green_neighbour_centroid_level: float
    blue_neighbour_centroid_level: float
    green_blue_energy_ratio: float
    green_red_energy_ratio: float
    blue_red_energy_ratio: float
    red_wavelet_horizontal_mean_abs_level: float
    red_wavelet_vertical_mean_abs_level: float
    red_wavelet_diagonal_mean_abs_level: float
    green_wavelet_horizontal_mean_abs_level: float
    green_wavelet_vertical_mean_abs_level: float
    green_wavelet_diagonal_mean_abs_level: float
    blue_wavelet_horizontal_mean_abs_level: float
    blue_wavelet_vertical_mean_abs_level: float
    blue_wavelet_diagonal_mean_abs_level: float
    iqm_mean_absolute_error_level: float
    iqm_mean_square_error_level2: float
    iqm_modified_infinity_norm_level: float
    iqm_normalised_cross_correlation: float
    iqm_czekanowski_correlation: float
    iqm_spectral_magnitude_error_level2: float
    iqm_spectral_phase_error_rad2: float
    iqm_spectral_phase_magnitude_error: float
    iqm_block_spectral_magnitude_error_level2: float
    iqm_block_spectral_phase_error_rad2: float
    iqm_block_spectral_phase_magnitude_error: float
    iqm_hvs_normalised_absolute_error: float
    iqm_hvs_normalised_mean_square_error: float
    greyscale: bool = False

    def as_vector(self) -> np.ndarray:
        """The 34 features as float64, in :data:`FEATURE_NAMES` order."""
        return np.array([getattr(self, name) for name in FEATURE_NAMES], dtype=np.float64)

    def to_json(self) -> dict[str, float]:
        """``{name: value}`` for the 34 features, the ``kharrazi`` object of
        ``lensprint analyze --json``."""
        return {name: float(getattr(self, name)) for name in FEATURE_NAMES}


def _validated_planes(rgb: np.ndarray) -> tuple[list[np.ndarray], bool]:
    """The image's uint8 channel planes (one when greyscale) and whether it is grey."""
    image = np.asarray(rgb)
    if image.dtype != np.uint8:
        raise AnalysisError(
            f"rgb must be a uint8 image, got dtype {image.dtype}", code="invalid_image"
        )
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
        raise AnalysisError(
            f"rgb must be HxWx3 (RGB) or HxW (grey), got shape {image.shape}",
            code="invalid_image",
        )
    rows, cols = image.shape[:2]
    if min(rows, cols) < MIN_SIDE_PX:
        raise AnalysisError(
            f"image {cols}x{rows} px is smaller than the {MIN_SIDE_PX}x{MIN_SIDE_PX} px "
            "block the Kharrazi features need",
            code="image_too_small",
        )
    if image.ndim == 2:
        return [np.ascontiguousarray(image)], True
    planes = list(cv2.split(np.ascontiguousarray(image)))
    grey = np.array_equal(planes[0], planes[1]) and np.array_equal(planes[0], planes[2])
    return ([planes[0]] if grey else planes), grey


def compute_kharrazi(rgb: np.ndarray) -> KharraziFeatures:
    """The 34 Kharrazi et al. (ICIP 2004) features of an image.

    Parameters
    ----------
    rgb : numpy.ndarray
        H x W x 3 ``uint8`` image in **RGB** order (as decoded by Pillow; an
        OpenCV BGR image must be flipped first), or an H x W ``uint8`` grey
        image.  Both sides must be at least :data:`MIN_SIDE_PX`.

    Returns
    -------
    KharraziFeatures
        Frozen dataclass of 34 floats named as in :data:`FEATURE_NAMES`, plus
        ``greyscale``.  A grey image (2-D, or three equal channels) is measured
        once and its values repeated for R, G and B.

    Raises
    ------
    AnalysisError
        ``invalid_image`` for a wrong dtype or shape, ``image_too_small`` below
        the block size.
    """
    planes, greyscale = _validated_planes(rgb)
    rgb_planes = planes * 3 if greyscale else planes
    values: list[float] = []
    values += channel_means_level(rgb_planes)
    values += channel_pair_correlations(rgb_planes)
    centroids = [neighbour_distribution_centroid_level(p) for p in planes]
    values += centroids * 3 if greyscale else centroids
    values += energy_ratios(rgb_planes)
    wavelets = [haar_detail_mean_abs_level(p) for p in planes]
    for channel_bands in (wavelets * 3 if greyscale else wavelets):
        values += channel_bands
    iqms = compute_image_quality_measures(planes)
    values += [float(getattr(iqms, field.name)) for field in fields(ImageQualityMeasures)]
    if not np.all(np.isfinite(values)):  # a bug, never bad input: fail loudly
        bad = [n for n, v in zip(FEATURE_NAMES, values, strict=True) if not np.isfinite(v)]
        raise AssertionError(f"non-finite Kharrazi features: {bad}")
    return KharraziFeatures(*values, greyscale=greyscale)
