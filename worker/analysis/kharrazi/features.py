"""The 34 image statistics of Kharrazi, Sencar and Memon for source-camera identification.

M. Kharrazi, H. T. Sencar, N. Memon, "Blind source camera identification",
Proc. ICIP 2004, pp. 709-712, doi:10.1109/ICIP.2004.1418853, Table 1: 21 colour
features (:mod:`lensprint.worker.analysis.kharrazi.color_features`) and 13 image quality
measures between the image and a denoised copy
(:mod:`lensprint.worker.analysis.kharrazi.iqm_features`).

``kharrazi-3`` (:func:`compute_kharrazi`) takes the same 34 statistics over a
fixed budget of full-resolution tiles
(:mod:`lensprint.worker.analysis.kharrazi.tiles`), so that a 12-megapixel photo
costs what a 1.5-megapixel one does; ``kharrazi-2``, the same statistics over
the whole frame, stays available as :func:`compute_kharrazi_full_frame`.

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

from lensprint.worker.analysis.errors import AnalysisError
from lensprint.worker.analysis.kharrazi.color_features import (
    channel_means_level,
    channel_pair_correlations,
    energy_ratios,
    haar_detail_mean_abs_level,
    neighbour_pair_sums,
)
from lensprint.worker.analysis.kharrazi.iqm_features import (
    BLOCK_SIZE_PX,
    ImageQualityMeasures,
    compute_tile_image_quality_measures,
)
from lensprint.worker.analysis.kharrazi.scratch_buffers import _thread_scratch
from lensprint.worker.analysis.kharrazi.tiles import (
    DEFAULT_TILE_BUDGET,
    select_tiles,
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


def _validated_image(rgb: np.ndarray) -> np.ndarray:
    """The image as H x W (grey) or H x W x 3 uint8, checked for dtype, shape and size."""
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
    return image


def _is_grey(image: np.ndarray) -> bool:
    """True for a 2-D image or one whose three channels are identical everywhere."""
    if image.ndim == 2:
        return True
    # A sparse sample first: a colour photo differs there, and the whole-frame
    # comparison (tens of ms at 12 MP) is only made for the rare grey one.
    sample = image[::16, ::16]
    if not (np.array_equal(sample[..., 0], sample[..., 1])
            and np.array_equal(sample[..., 0], sample[..., 2])):
        return False
    return bool(np.array_equal(image[..., 0], image[..., 1])
                and np.array_equal(image[..., 0], image[..., 2]))


def _tile_planes(tile: np.ndarray, greyscale: bool) -> list[np.ndarray]:
    """The contiguous uint8 channel planes of one tile (one plane when grey)."""
    if tile.ndim == 2:
        return [np.ascontiguousarray(tile)]
    if greyscale:
        return [np.ascontiguousarray(tile[:, :, 0])]
    return list(cv2.split(np.ascontiguousarray(tile)))


def _stacked_tile_planes(tiles: list[np.ndarray],
                         greyscale: bool) -> tuple[list[np.ndarray], list[list[np.ndarray]]]:
    """The channel planes of equally sized tiles stacked top to bottom (their
    union), and per tile its planes as row slices of those (contiguous views).

    One copy and one channel split for all tiles, instead of a split per tile
    and a concatenation of the planes afterwards: the same pixels, written into
    the thread's reused work arrays (fresh ones cost their first-touch page
    faults).
    """
    scratch = _thread_scratch()
    rows = tiles[0].shape[0]
    shape = (rows * len(tiles), tiles[0].shape[1])
    stacked = np.concatenate(tiles, axis=0, out=scratch("tile_stack", shape + tiles[0].shape[2:],
                                                        np.uint8))
    if stacked.ndim == 2 or greyscale:
        union = [scratch("tile_plane0", shape, np.uint8)]
        np.copyto(union[0], stacked if stacked.ndim == 2 else stacked[:, :, 0])
    else:
        union = list(cv2.split(stacked, [scratch(f"tile_plane{k}", shape, np.uint8)
                                         for k in range(3)]))
    return union, [[plane[start:start + rows] for plane in union]
                   for start in range(0, stacked.shape[0], rows)]


def _features_of_tiles(tiles: list[list[np.ndarray]], greyscale: bool,
                       union: list[np.ndarray] | None = None) -> KharraziFeatures:
    """The 34 features over equally sized tiles, each given as its channel planes.

    Colour statistics are those of the union of the tiles' pixels (pixel
    statistics: means, correlations, energies over the pooled pixels; the
    neighbour pairs and Haar blocks of each tile, none across a tile's border).
    Each image quality measure is the mean over the tiles of its value with the
    tile taken as the image (its own denoised copy, DFT, blocks and HVS band).
    One tile holding the whole frame gives the full-frame definition.
    ``union``, when given, is the tiles' planes stacked top to bottom
    (:func:`_stacked_tile_planes`), else it is made here.
    """
    n_planes = len(tiles[0])
    tile_rows = tiles[0][0].shape[0]
    if union is None:
        union = tiles[0] if len(tiles) == 1 else [
            np.concatenate([t[k] for t in tiles], axis=0) for k in range(n_planes)]
    rgb_union = union * 3 if greyscale else union
    values: list[float] = []
    values += channel_means_level(rgb_union)
    values += channel_pair_correlations(rgb_union)
    centroids = []
    for plane in union:
        n_pairs, lower_sum = neighbour_pair_sums(plane, tile_rows)
        centroids.append(lower_sum / n_pairs + 0.5 if n_pairs else float(cv2.mean(plane)[0]))
    values += centroids * 3 if greyscale else centroids
    values += energy_ratios(rgb_union)
    # Equal tiles hold equally many Haar coefficients: the mean over tiles of
    # each tile's mean |coefficient| is the mean over all of them, which is
    # taken over the union when its 2x2 blocks cannot straddle two tiles.
    if tile_rows % 2 == 0:
        wavelets = [haar_detail_mean_abs_level(plane) for plane in union]
    else:
        wavelets = [np.mean([haar_detail_mean_abs_level(t[k]) for t in tiles], axis=0).tolist()
                    for k in range(n_planes)]
    for channel_bands in (wavelets * 3 if greyscale else wavelets):
        values += channel_bands
    per_tile = compute_tile_image_quality_measures(tiles)
    values += [float(np.mean([getattr(iqms, f.name) for iqms in per_tile]))
               for f in fields(ImageQualityMeasures)]
    if not np.all(np.isfinite(values)):  # a bug, never bad input: fail loudly
        bad = [n for n, v in zip(FEATURE_NAMES, values, strict=True) if not np.isfinite(v)]
        raise AssertionError(f"non-finite Kharrazi features: {bad}")
    return KharraziFeatures(*values, greyscale=greyscale)


def compute_kharrazi(rgb: np.ndarray, *, budget: int = DEFAULT_TILE_BUDGET) -> KharraziFeatures:
    """The 34 Kharrazi et al. (ICIP 2004) features of an image (``kharrazi-3``).

    Measured on at most ``budget`` full-resolution tiles chosen by
    :func:`~lensprint.worker.analysis.kharrazi.tiles.select_tiles` (never on a
    downscaled copy: the statistics exist to catch pixel-scale processing), so
    the cost does not grow with the megapixels.  An image no larger than one tile
    (:data:`~lensprint.worker.analysis.kharrazi.tiles.TILE_SIDE_PX` square) is measured whole, as by
    :func:`compute_kharrazi_full_frame`.  How the tiles' values combine is
    described in :func:`_features_of_tiles`.

    Parameters
    ----------
    rgb : numpy.ndarray
        H x W x 3 ``uint8`` image in **RGB** order (as decoded by Pillow; an
        OpenCV BGR image must be flipped first), or an H x W ``uint8`` grey
        image.  Both sides must be at least :data:`MIN_SIDE_PX`.
    budget : int
        Tiles measured; the default :data:`DEFAULT_TILE_BUDGET` is the one
        ``kharrazi-3`` stands for (another budget gives other values).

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
    image = _validated_image(rgb)
    greyscale = _is_grey(image)
    choice = select_tiles(image, budget)
    union, tiles = _stacked_tile_planes(choice.cut(image), greyscale)
    return _features_of_tiles(tiles, greyscale, union)


def compute_kharrazi_full_frame(rgb: np.ndarray) -> KharraziFeatures:
    """The 34 features over the whole frame: the ``kharrazi-2`` definition.

    Kept for comparison (``bench/kharrazi_budget.py``, ``bench/features.py``);
    the analysis stores :func:`compute_kharrazi`.  Parameters, returns and errors
    as there.
    """
    image = _validated_image(rgb)
    greyscale = _is_grey(image)
    return _features_of_tiles([_tile_planes(image, greyscale)], greyscale)
