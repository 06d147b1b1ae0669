"""The denoiser of the image quality measures and its exact DCT-II response.

Every IQM compares a channel C with its denoised copy Ĉ, the Gaussian
low-pass of Avcibas, Memon and Sankur's steganalysis ("Steganalysis using
image quality metrics", IEEE TIP 12(2), 2003, doi:10.1109/TIP.2002.807363).
With half-sample symmetric borders the filter is diagonal in the DCT-II
(Martucci's symmetric convolution, IEEE TSP 42(5), 1994), so the HVS measures
(:mod:`lensprint.worker.analysis.kharrazi.iqm_hvs`) get DCT(Ĉ) from DCT(C) by a gain
(:func:`_denoise_dct_gain`) instead of a transform of their own.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

#: Denoiser: Gaussian low-pass, 3x3, sigma 0.5 px, as in Avcibas et al.'s
#: steganalysis.  Half-sample symmetric borders (OpenCV BORDER_REFLECT) make it
#: exactly diagonal in the DCT-II, which the HVS measures use.
DENOISE_KERNEL_PX = 3
DENOISE_SIGMA_PX = 0.5
DENOISE_BORDER = cv2.BORDER_REFLECT


def denoise(channel: np.ndarray, dst: np.ndarray | None = None) -> np.ndarray:
    """The denoised copy Ĉ of a float32 channel (3x3 Gaussian, sigma 0.5 px),
    written into ``dst`` when given.

    Kept as float32, not rounded back to 8 bits: rounding would add its own
    quantisation noise to the difference being measured.
    """
    return cv2.GaussianBlur(
        channel, (DENOISE_KERNEL_PX, DENOISE_KERNEL_PX), DENOISE_SIGMA_PX,
        dst=dst, borderType=DENOISE_BORDER,
    )


@lru_cache(maxsize=8)
def _denoise_dct_gain(length: int) -> np.ndarray:
    """Frequency response of the 1-D denoising kernel on DCT-II index u.

    A symmetric kernel (w1, w0, w1) applied with half-sample symmetric borders
    is diagonal in the DCT-II (Martucci's symmetric convolution, IEEE TSP 42(5),
    1994): DCT(Ĉ)(u) = (w0 + 2 w1 cos(pi u / n)) DCT(C)(u).
    """
    kernel = cv2.getGaussianKernel(DENOISE_KERNEL_PX, DENOISE_SIGMA_PX)[:, 0]
    w1, w0 = kernel[0], kernel[1]
    return (w0 + 2.0 * w1 * np.cos(np.pi * np.arange(length) / length)).astype(np.float32)
