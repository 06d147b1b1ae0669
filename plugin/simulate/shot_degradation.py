"""What a hand-held street shot adds: slight defocus, camera shake, JPEG loss.

Applied to the developed image of the hard scenes (``street``), before the camera's
own JPEG encoding: a Gaussian defocus, a short linear motion blur (shake during the
exposure), and one JPEG generation at quality 70-95 (the block noise of a low
quality setting or a phone's processing), so that edges are as soft and noisy as
in real photos.  The file's own quantisation tables remain the camera's.
"""

from __future__ import annotations

import math

import cv2
import numpy as np


def motion_kernel(length_px: float, angle_rad: float) -> np.ndarray:
    """Normalised line kernel of the given length and direction (camera shake)."""
    size = int(math.ceil(length_px)) | 1
    kernel = np.zeros((size, size), np.float32)
    centre = size // 2
    half = 0.5 * length_px
    dx, dy = half * math.cos(angle_rad), half * math.sin(angle_rad)
    # Drawn at 16x sub-pixel precision and anti-aliased, so short lengths stay smooth.
    shift = 4
    start = (round((centre - dx) * 16), round((centre - dy) * 16))
    end = (round((centre + dx) * 16), round((centre + dy) * 16))
    cv2.line(kernel, start, end, 1.0, 1, cv2.LINE_AA, shift)
    total = float(kernel.sum())
    if total <= 0:
        kernel[centre, centre] = 1.0
        total = 1.0
    return kernel / total


def degrade_shot(rng: np.random.Generator, image: np.ndarray) -> tuple[np.ndarray, dict]:
    """Defocus, shake and one JPEG generation of a uint8 RGB image.

    Returns the degraded image and what was applied (for the record).
    """
    sigma = float(rng.uniform(0.3, 1.0))
    shake_px = float(rng.uniform(0.0, 3.0))
    angle = float(rng.uniform(0.0, math.pi))
    quality = int(rng.integers(70, 96))
    out = cv2.GaussianBlur(image, (0, 0), sigma)
    if shake_px >= 1.0:
        out = cv2.filter2D(out, -1, motion_kernel(shake_px, angle),
                           borderType=cv2.BORDER_REFLECT)
    ok, encoded = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("JPEG encoding of a simulated shot failed")
    out = cv2.imdecode(encoded, cv2.IMREAD_UNCHANGED)
    return out, {"defocus_sigma_px": sigma, "shake_px": shake_px, "jpeg_quality": quality}
