"""Removal of the patterns that every camera of a model shares (Chen et al. 2008).

Demosaicing, JPEG's 8x8 blocks and row/column readout leave periodic artefacts in
every noise residual of a camera model. They would make two units of one model
correlate, so they are removed from residuals and fingerprints alike, as in
Chen, M., Fridrich, J., Goljan, M. & Lukáš, J., "Determining image origin and
integrity using sensor noise", IEEE Trans. Information Forensics and Security 3(1),
74–90 (2008), doi:10.1109/TIFS.2007.916285, section IV: zero-mean of rows and
columns on each of the four colour-filter-array sub-grids, then a Wiener filter of
the DFT magnitudes that keeps the flat (white) part of the spectrum and removes its
peaks.
"""

from __future__ import annotations

import numpy as np
import scipy.fft

from lensprint.worker.analysis.prnu.wavelet_denoise import shrinkage_residual


def zero_mean_cfa(pattern: np.ndarray) -> np.ndarray:
    """Subtract the row and column means on each 2x2 colour-filter sub-grid.

    Parameters
    ----------
    pattern : numpy.ndarray
        2-D residual or fingerprint.

    Returns
    -------
    numpy.ndarray
        float32 copy whose every row and column of each sub-grid has zero mean.
    """
    out = np.array(pattern, dtype=np.float32, copy=True)
    if out.ndim != 2:
        raise ValueError(f"pattern must be 2-D, got shape {out.shape}")
    for row_phase in (0, 1):
        for col_phase in (0, 1):
            grid = out[row_phase::2, col_phase::2]
            grid -= grid.mean(axis=1, keepdims=True)
            grid -= grid.mean(axis=0, keepdims=True)
    return out


def wiener_dft(pattern: np.ndarray) -> np.ndarray:
    """Flatten the spectrum of a pattern: shrink the peaks of its DFT magnitude.

    Parameters
    ----------
    pattern : numpy.ndarray
        2-D float residual or fingerprint.

    Returns
    -------
    numpy.ndarray
        float32 pattern whose DFT magnitude passed :func:`shrinkage_residual`
        with the pattern's own variance as the noise level; phases are kept.
    """
    plane = np.asarray(pattern, dtype=np.float32)
    # Orthonormal scaling: the mean squared magnitude equals the pattern's variance.
    spectrum = scipy.fft.fft2(plane, norm="ortho", workers=1)
    magnitude = np.abs(spectrum).astype(np.float32)
    noise_variance = float(plane.var())
    if noise_variance == 0.0:
        return np.zeros_like(plane)
    flattened = shrinkage_residual(magnitude, noise_variance)
    gain = np.divide(flattened, magnitude, out=np.zeros_like(magnitude), where=magnitude > 0)
    return scipy.fft.ifft2(spectrum * gain, norm="ortho", workers=1).real.astype(np.float32)


def remove_linear_pattern(pattern: np.ndarray) -> np.ndarray:
    """Zero-mean per CFA sub-grid, then the DFT Wiener filter (Chen et al. 2008)."""
    return wiener_dft(zero_mean_cfa(pattern))
