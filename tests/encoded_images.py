"""Small encoded test images: seeded noise rasters and their JPEG bytes."""

import cv2
import numpy as np


def noise_pixels(shape: tuple[int, ...], dtype=np.uint8, seed: int = 7) -> np.ndarray:
    """Uniform noise over the dtype's whole range (seeded)."""
    rng = np.random.default_rng(seed)
    return rng.integers(0, np.iinfo(dtype).max, size=shape, endpoint=True).astype(dtype)


def jpeg_bytes(pixels: np.ndarray, quality: int = 90) -> bytes:
    """OpenCV's (libjpeg's) JPEG encoding of a BGR or greyscale raster."""
    ok, encoded = cv2.imencode(".jpg", pixels, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return encoded.tobytes()
