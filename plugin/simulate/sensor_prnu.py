"""Each simulated unit's photo-response non-uniformity (PRNU), and its model's shared part.

A real sensor's pixels differ in sensitivity by about 0.5–1 % (the PRNU, unique to
the unit), and every sensor of a model shares column/row gain patterns of its
readout. The simulator multiplies the linear raw signal by ``1 + K`` before noise
and demosaicing (as the sensor does, before everything the camera's processing
then smears): K is the unit's white pattern of standard deviation drawn in
[0.5 %, 1 %], plus the model's column and row gains (the same for every unit of
the model, so two units of one model differ only in PRNU, optical centre and the
per-unit spread of the distortion). The model's part is what the fingerprint's
linear-pattern removal must take out (Chen et al. 2008, section IV).
"""

from __future__ import annotations

import hashlib
from functools import lru_cache

import numpy as np

UNIT_SIGMA_RANGE = (0.005, 0.01)
"""Range of the per-unit PRNU standard deviation (fraction of the signal)."""

MODEL_COLUMN_SIGMA, MODEL_ROW_SIGMA = 0.003, 0.002
"""Standard deviation of the model's shared column and row gains."""


def _seed(*parts: str) -> int:
    digest = hashlib.sha256("|".join(parts).encode()).digest()
    return int.from_bytes(digest[:8], "big")


@lru_cache(maxsize=4)
def unit_prnu(camera_name: str, unit_seed: int, rows: int, cols: int) -> np.ndarray:
    """The multiplicative pattern K of one simulated unit (read-only float32 array).

    Parameters
    ----------
    camera_name : str
        The simulated model's name (fixes the shared column/row part).
    unit_seed : int
        The unit's seed (fixes its own pattern and its strength).
    rows, cols : int
        Sensor raster size.
    """
    model_rng = np.random.default_rng(_seed("prnu-model", camera_name.lower(), f"{rows}x{cols}"))
    shared = (model_rng.normal(0.0, MODEL_COLUMN_SIGMA, (1, cols))
              + model_rng.normal(0.0, MODEL_ROW_SIGMA, (rows, 1)))
    unit_rng = np.random.default_rng(_seed("prnu-unit", camera_name.lower(), str(unit_seed)))
    sigma = unit_rng.uniform(*UNIT_SIGMA_RANGE)
    pattern = (shared + unit_rng.normal(0.0, sigma, (rows, cols))).astype(np.float32)
    pattern.flags.writeable = False
    return pattern


def apply_prnu(raw_linear: np.ndarray, pattern: np.ndarray) -> np.ndarray:
    """The raw signal as the sensor's non-uniform pixels respond to it: ``raw · (1 + K)``."""
    if raw_linear.shape != pattern.shape:
        raise ValueError(f"raw of shape {raw_linear.shape}, PRNU of shape {pattern.shape}")
    return raw_linear * (np.float32(1.0) + pattern)
