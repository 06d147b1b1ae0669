"""The maximum-likelihood estimate of a sensor's PRNU fingerprint (Chen et al. 2008).

Every photo's residual is W_i = I_i·K + Ξ_i (the sensor's multiplicative pattern K
times the scene, plus noise), so the maximum-likelihood estimate from N photos is
K̂ = Σ W_i·I_i / Σ I_i² (Chen, Fridrich, Goljan & Lukáš 2008, eq. 4,
doi:10.1109/TIFS.2007.916285), with saturated pixels left out of both sums since
they hold no pattern. The estimate is then freed of the model's shared patterns
(:func:`~lensprint.worker.analysis.prnu.linear_pattern.remove_linear_pattern`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from lensprint.worker.analysis.prnu.linear_pattern import remove_linear_pattern
from lensprint.worker.analysis.prnu.residual import CropResidual


@dataclass(frozen=True, eq=False)
class OrientedResidual:
    """A reference's residual turned to the fingerprint's (sensor) orientation.

    Attributes
    ----------
    residual, intensity : numpy.ndarray
        float32 W and I on the sensor crop.
    saturated : numpy.ndarray
        bool mask of the pixels left out.
    """

    residual: np.ndarray
    intensity: np.ndarray
    saturated: np.ndarray

    @classmethod
    def turned(cls, crop_residual: CropResidual, quarter_turns: int) -> OrientedResidual:
        """``crop_residual`` rotated by ``numpy.rot90(…, quarter_turns)``."""
        return cls(*(np.ascontiguousarray(np.rot90(array, quarter_turns))
                     for array in (crop_residual.residual, crop_residual.intensity,
                                   crop_residual.saturated)))


def fingerprint_sums(references: Iterable[OrientedResidual]) -> tuple[np.ndarray, np.ndarray, int]:
    """Σ W·I and Σ I² over the references' unsaturated pixels, and their count.

    Raises
    ------
    ValueError
        When there is no reference or their shapes differ.
    """
    numerator = denominator = None
    count = 0
    for reference in references:
        weight = np.where(reference.saturated, 0.0, reference.intensity).astype(np.float64)
        if numerator is None:
            numerator = np.zeros(weight.shape)
            denominator = np.zeros(weight.shape)
        elif weight.shape != numerator.shape:
            raise ValueError(f"reference of shape {weight.shape}, fingerprint "
                             f"{numerator.shape}")
        numerator += reference.residual * weight
        denominator += weight * weight
        count += 1
    if numerator is None:
        raise ValueError("a fingerprint needs at least one reference")
    return numerator, denominator, count


def fingerprint_from_sums(numerator: np.ndarray, denominator: np.ndarray) -> np.ndarray:
    """K̂ = Σ W·I / Σ I², zero where no reference saw the pixel, shared patterns removed."""
    raw = np.divide(numerator, denominator, out=np.zeros_like(numerator),
                    where=denominator > 0)
    return remove_linear_pattern(raw.astype(np.float32))


def estimate_fingerprint(references: Iterable[OrientedResidual]) -> np.ndarray:
    """The fingerprint K̂ of a unit from its references' residuals (float32)."""
    numerator, denominator, _ = fingerprint_sums(references)
    return fingerprint_from_sums(numerator, denominator)
