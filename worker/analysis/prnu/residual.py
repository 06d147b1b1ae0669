"""A photo's noise residual on the central crop a fingerprint covers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lensprint.worker.analysis.prnu.geometry import SensorCrop
from lensprint.worker.analysis.prnu.wavelet_denoise import LEVELS, noise_residual

LUMA_WEIGHTS = (0.299, 0.587, 0.114)
"""ITU-R BT.601 weights of the luminance whose residual is taken. Chen et al. (2008)
denoise each colour channel and combine the residuals with these weights; the
denoiser is linear enough that the luminance's residual gave the same PCE on the
realdev/prnu phones (6 naturals within 1 %, leave-one-out within 1.3 %) at a
third of the cost (bench/prnu.py)."""

SATURATION_LEVEL = 250.0
"""Pixels at or above this grey level in any channel are taken as saturated: they
carry no PRNU (Chen et al. 2008 mask them out of the fingerprint)."""

MARGIN = 2 ** (LEVELS + 2)
"""Pixels of context kept around the crop while denoising (64, the support of the
coarsest db4 level), so the crop's own edge does not enter the residual."""


@dataclass(frozen=True, eq=False)
class CropResidual:
    """The residual and intensity of a photo's central crop.

    Attributes
    ----------
    residual : numpy.ndarray
        float32 noise residual W of the luminance (Lukáš et al. 2006), zero at
        saturated pixels.
    intensity : numpy.ndarray
        float32 luminance I of the same pixels, in 8-bit grey levels.
    saturated : numpy.ndarray
        bool mask of the saturated pixels.
    photo_rows, photo_cols : int
        Size of the whole photo the crop was taken from.
    """

    residual: np.ndarray
    intensity: np.ndarray
    saturated: np.ndarray
    photo_rows: int
    photo_cols: int


def crop_residual(rgb: np.ndarray, crop: SensorCrop) -> CropResidual:
    """The noise residual of a photo on the crop of ``crop``, in the photo's orientation.

    Parameters
    ----------
    rgb : numpy.ndarray
        ``(rows, cols, 3)`` uint8 raster of a photo comparable with ``crop``
        (see :meth:`SensorCrop.rotations_for`).
    crop : SensorCrop
        The sensor crop to cover.

    Returns
    -------
    CropResidual
    """
    image = np.asarray(rgb)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"rgb must be (rows, cols, 3), got shape {image.shape}")
    rows, cols = image.shape[:2]
    if not crop.rotations_for(rows, cols):
        raise ValueError(f"a {cols}x{rows} photo is not comparable with a "
                         f"{crop.size_text} sensor")
    row_window, col_window = crop.photo_window(rows, cols)
    top, left = max(row_window.start - MARGIN, 0), max(col_window.start - MARGIN, 0)
    bottom, right = min(row_window.stop + MARGIN, rows), min(col_window.stop + MARGIN, cols)
    inner = (slice(row_window.start - top, row_window.stop - top),
             slice(col_window.start - left, col_window.stop - left))
    luminance = image[top:bottom, left:right].astype(np.float32) @ np.asarray(
        LUMA_WEIGHTS, dtype=np.float32)
    residual = np.ascontiguousarray(noise_residual(luminance)[inner])
    intensity = np.ascontiguousarray(luminance[inner])
    saturated = (image[row_window, col_window] >= SATURATION_LEVEL).any(axis=2)
    residual[saturated] = 0.0
    return CropResidual(residual, intensity, saturated, rows, cols)
