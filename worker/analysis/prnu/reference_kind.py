"""Whether a reference photo is a flat field (sky, white wall) or a natural scene.

Flat, bright, unsaturated references give the best fingerprint (Chen et al. 2008);
natural ones need many more. The kind is judged from the content, so that the
examiner's fingerprint quality report does not depend on how files were named.
"""

from __future__ import annotations

import cv2
import numpy as np

FLAT_MAX_VARIATION = 0.1
"""Largest coefficient of variation of the 32 x 32 block means of a flat field
(the realdev/prnu flats: 0.03–0.05; their natural photos: 0.25–0.42)."""

FLAT_MAX_EDGE_FRACTION = 0.01
"""Largest fraction of pixels on an edge (smoothed gradient above 20 grey levels per
pixel) of a flat field (realdev/prnu flats: 0; natural photos: 0.28–0.50)."""


def is_flat_field(intensity: np.ndarray) -> bool:
    """True when a crop's intensity is a smooth, edge-free field.

    Parameters
    ----------
    intensity : numpy.ndarray
        2-D luminance in grey levels (float32).
    """
    plane = np.asarray(intensity, dtype=np.float32)
    blocks = cv2.resize(plane, (32, 32), interpolation=cv2.INTER_AREA)
    mean = float(blocks.mean())
    if mean <= 0.0:
        return False
    gradient = np.abs(cv2.Sobel(cv2.GaussianBlur(plane, (0, 0), 2), cv2.CV_32F, 1, 0))
    return (float(blocks.std()) / mean < FLAT_MAX_VARIATION
            and float(np.mean(gradient > 20)) < FLAT_MAX_EDGE_FRACTION)
