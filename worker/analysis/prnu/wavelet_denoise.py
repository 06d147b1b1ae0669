"""The wavelet noise residual of Lukáš, Fridrich & Goljan (2006).

The sensor's photo-response non-uniformity lives in the high-frequency noise of
an image. The residual W = I − F(I) is taken with the denoiser F of
Lukáš, J., Fridrich, J. & Goljan, M., "Digital camera identification from sensor
pattern noise", IEEE Trans. Information Forensics and Security 1(2), 205–214
(2006), doi:10.1109/TIFS.2006.873602, appendix A: a 4-level db4 wavelet
decomposition whose detail bands are shrunk by a local adaptive Wiener filter
(the smallest of the local variance estimates over 3, 5, 7 and 9 pixel windows)
for a white noise of standard deviation σ₀. The residual is what the filter
removes, computed directly in the wavelet domain: the approximation band holds
scene content only, so it is left out (zero).
"""

from __future__ import annotations

import cv2
import numpy as np
import pywt

WAVELET = "db4"
"""Daubechies 4 (8 taps), as in the paper."""

LEVELS = 4
"""Decomposition levels, as in the paper."""

SIGMA0 = 3.0
"""σ₀ of the assumed white noise, in 8-bit grey levels (the paper's choice, within
the 3–5 range the literature uses)."""

WINDOWS = (3, 5, 7, 9)
"""Square windows of the local variance estimates (the paper's)."""


def shrinkage_residual(band: np.ndarray, noise_variance: float) -> np.ndarray:
    """The part of a band that a local adaptive Wiener filter removes as noise.

    Parameters
    ----------
    band : numpy.ndarray
        2-D float32 array (wavelet detail coefficients, or DFT magnitudes).
    noise_variance : float
        σ₀², the variance of the white noise the filter assumes.

    Returns
    -------
    numpy.ndarray
        ``band · σ₀² / (σ̂² + σ₀²)`` where σ̂² is the smallest over :data:`WINDOWS`
        of ``max(0, local mean of band² − σ₀²)`` (Lukáš et al. 2006, eq. A.2).
    """
    energy = band * band
    local_variance = None
    for size in WINDOWS:
        # Box means with mirrored borders: the band's edge is not a periodic seam.
        mean_energy = cv2.boxFilter(energy, -1, (size, size), borderType=cv2.BORDER_REFLECT)
        local_variance = (mean_energy if local_variance is None
                          else np.minimum(local_variance, mean_energy))
    local_variance = np.maximum(local_variance - noise_variance, 0.0)
    return band * (noise_variance / (local_variance + noise_variance))


def noise_residual(channel: np.ndarray, *, sigma0: float = SIGMA0) -> np.ndarray:
    """The noise residual W = I − F(I) of one image channel.

    Parameters
    ----------
    channel : numpy.ndarray
        2-D array of intensities in 8-bit grey levels (any real dtype).
    sigma0 : float, optional
        σ₀ of the denoiser, in grey levels.

    Returns
    -------
    numpy.ndarray
        float32 residual of the same shape.

    Notes
    -----
    The decomposition uses periodic extension (``mode="periodization"``) so that
    every level has exactly half the size of the previous one; the channel is
    padded by reflection to a multiple of 2**LEVELS first and the pad removed after.
    """
    plane = np.asarray(channel, dtype=np.float32)
    if plane.ndim != 2:
        raise ValueError(f"channel must be 2-D, got shape {plane.shape}")
    rows, cols = plane.shape
    step = 2 ** LEVELS
    pad_rows, pad_cols = (-rows) % step, (-cols) % step
    if pad_rows or pad_cols:
        plane = np.pad(plane, ((0, pad_rows), (0, pad_cols)), mode="reflect")
    # A raster too small for four levels (under ~112 px) gets as many as it holds.
    levels = max(1, min(LEVELS, pywt.dwt_max_level(min(rows, cols), WAVELET)))
    coefficients = pywt.wavedec2(plane, WAVELET, mode="periodization", level=levels)
    noise_variance = float(sigma0) ** 2
    shrunk = [np.zeros_like(coefficients[0])]
    for details in coefficients[1:]:
        shrunk.append(tuple(shrinkage_residual(np.ascontiguousarray(band, dtype=np.float32),
                                               noise_variance)
                            for band in details))
    residual = pywt.waverec2(shrunk, WAVELET, mode="periodization")
    return np.ascontiguousarray(residual[:rows, :cols], dtype=np.float32)
