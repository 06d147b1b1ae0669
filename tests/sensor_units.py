"""Small seeded sensors with a known PRNU, for the prnu tests."""

from __future__ import annotations

import numpy as np


def prnu_pattern(rng: np.random.Generator, rows: int, cols: int, sigma: float = 0.01):
    """A unit's multiplicative pattern K (white, σ = 1 % of the signal)."""
    return rng.normal(0.0, sigma, (rows, cols)).astype(np.float32)


def expose(rng: np.random.Generator, scene: np.ndarray, pattern: np.ndarray,
           read_noise: float = 2.0) -> np.ndarray:
    """``scene · (1 + K)`` plus shot-like and read noise, as uint8 RGB."""
    signal = scene * (1.0 + pattern[:, :, None])
    noisy = signal + rng.normal(0.0, 1.0, signal.shape) * np.sqrt(read_noise ** 2
                                                                  + 0.05 * signal)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def flat_scene(rng: np.random.Generator, rows: int, cols: int) -> np.ndarray:
    """A bright wall with smooth shading (vignetting-like), slightly tinted."""
    r, c = np.mgrid[0:rows, 0:cols] / max(rows, cols)
    level = rng.uniform(140, 180) * (1.0 - 0.25 * ((r - 0.5) ** 2 + (c - 0.5) ** 2))
    return level[:, :, None] * np.array([1.0, 1.02, 0.97])


def natural_scene(rng: np.random.Generator, rows: int, cols: int) -> np.ndarray:
    """A textured scene: smooth colour waves and a few sharp rectangles."""
    r, c = np.mgrid[0:rows, 0:cols].astype(float)
    base = np.stack([110 + 50 * np.sin(c / rng.uniform(7, 15)),
                     100 + 45 * np.cos(r / rng.uniform(5, 12)),
                     90 + 40 * np.sin((r + c) / rng.uniform(9, 20))], axis=-1)
    for _ in range(6):
        top, left = rng.integers(0, rows - 20), rng.integers(0, cols - 20)
        base[top:top + rng.integers(10, 60), left:left + rng.integers(10, 60)] = \
            rng.uniform(30, 200, 3)
    return base


def textured_jpeg(rng: np.random.Generator, pattern: np.ndarray) -> bytes:
    """A grey textured JPEG (quality 95) of the pattern's size carrying ``pattern``
    as a multiplicative sensor noise, with a little read noise."""
    import cv2

    rows, cols = pattern.shape
    r, c = np.mgrid[0:rows, 0:cols]
    scene = 120 + 50 * np.sin(c / 13.0) * np.cos(r / 17.0)
    rgb = np.stack([scene * (1 + pattern)] * 3, axis=-1) + rng.normal(0, 1.0, (rows, cols, 3))
    ok, encoded = cv2.imencode(".jpg", np.clip(rgb, 0, 255).astype(np.uint8),
                               [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    return encoded.tobytes()
