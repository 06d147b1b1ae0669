"""Measured distortion against lensfun's calibration of the EXIF-claimed camera.

The reference-free ``lensfun_inconsistent`` check (SPEC §2): lensfun's database
calibrates thousands of real camera/lens models, so a file whose EXIF names such
a model can be checked with no enrolled reference camera at all. Distortions are
compared as displacements in pixels at the radius where they differ most.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# lensfun calibrates one sample of a model at discrete focal lengths; a real unit,
# focus and interpolation differ from it. Measured (bench/distortion_corpus.py):
# 7 genuine Canon PowerShot G2 photos at 7.0 mm differ from lensfun's 74 px corner
# displacement by 2.4–12.7 px (median 7.3 px, up to 17 %); with a 10 % floor three
# of them were flagged. 20 % of lensfun's worst displacement is tolerated on top of
# the measurement error, which still separates the simulated A80 from the EX-Z4.
DEFAULT_RELATIVE_FLOOR = 0.20  # part of versions.CHECKS_VERSION
# Sub-pixel line fits and the half-pixel centre convention leave about a pixel of
# displacement that no lens model resolves.
DEFAULT_ABSOLUTE_FLOOR_PX = 1.0
# Measurement standard errors are combined at this many sigmas (two-sided ~99.7 %
# for a Gaussian error).
DEFAULT_SIGMAS = 3.0


def worst_radius(delta_k1: float, delta_k2: float) -> float:
    """Radius in [0, 1] (half-diagonal units) maximising |Δk1 r³ + Δk2 r⁵|.

    The derivative 3Δk1 r² + 5Δk2 r⁴ vanishes at r² = -3Δk1 / (5Δk2); the maximum
    of the absolute value on [0, 1] is there (when inside) or at the corner r = 1.
    """
    candidates = [1.0]
    if delta_k2 != 0.0:
        r_squared = -3.0 * delta_k1 / (5.0 * delta_k2)
        if 0.0 < r_squared < 1.0:
            candidates.append(math.sqrt(r_squared))
    return max(candidates, key=lambda r: abs(delta_k1 * r**3 + delta_k2 * r**5))


def max_displacement(k1: float, k2: float) -> float:
    """Largest |k1 r³ + k2 r⁵| over r in [0, 1], in half-diagonals."""
    r = worst_radius(k1, k2)
    return abs(k1 * r**3 + k2 * r**5)


def displacement_std(r: float, k1_std: float | None, k2_std: float | None,
                     k1_k2_correlation: float | None) -> float:
    """Standard error of the displacement k1 r³ + k2 r⁵ at radius r, in half-diagonals.

    σ(r)² = r⁶σ₁² + 2ρ r⁸σ₁σ₂ + r¹⁰σ₂², with ρ clipped to [−1, 1]; missing stds
    count as 0 and a missing or non-finite ρ as 0.
    """
    s1, s2 = k1_std or 0.0, k2_std or 0.0
    rho = 0.0
    if k1_k2_correlation is not None and math.isfinite(k1_k2_correlation):
        rho = min(1.0, max(-1.0, float(k1_k2_correlation)))
    variance = r**6 * s1 * s1 + 2.0 * rho * r**8 * s1 * s2 + r**10 * s2 * s2
    # |ρ| = 1 with equal terms cancels exactly; rounding must not make it negative.
    return math.sqrt(max(variance, 0.0))


@dataclass(frozen=True)
class LensfunAgreement:
    """Measured versus lensfun distortion at the radius where they differ most.

    Attributes
    ----------
    worst_radius : float
        Half-diagonal units.
    difference_px : float
        |Δk1 r³ + Δk2 r⁵| × half-diagonal at ``worst_radius``.
    tolerance_px : float
    """

    worst_radius: float
    difference_px: float
    tolerance_px: float

    @property
    def consistent(self) -> bool:
        return self.difference_px <= self.tolerance_px

    def describe(self) -> str:
        return (f"{self.difference_px:.1f} px at r={self.worst_radius:.2f} "
                f"(tolerance {self.tolerance_px:.1f} px)")


def compare_with_lensfun(k1: float, k2: float, k1_std: float | None, k2_std: float | None,
                         lensfun_k: tuple[float, float], half_diagonal_px: float, *,
                         k1_k2_correlation: float | None = None,
                         sigmas: float = DEFAULT_SIGMAS,
                         relative_floor: float = DEFAULT_RELATIVE_FLOOR,
                         absolute_floor_px: float = DEFAULT_ABSOLUTE_FLOOR_PX,
                         ) -> LensfunAgreement:
    """Compare a measurement with lensfun's (k1, k2) for the same model, focal and size.

    The displacement difference d(r) = (Δk1 r³ + Δk2 r⁵)·h (h = half-diagonal in
    px, SPEC §1 units) is taken at the radius where it is largest. The tolerance
    there is ``sigmas``·σ(r)·h + ``relative_floor``·max|lensfun displacement|·h +
    ``absolute_floor_px`` with σ(r)² = r⁶σ₁² + 2ρ r⁸σ₁σ₂ + r¹⁰σ₂², the variance
    of the measured displacement at r (first-order propagation of the k1–k2
    covariance; ρ = ``k1_k2_correlation``).

    A missing std counts as 0; a missing ρ counts as 0, and that is the
    product's rule (``checks-1``: ``image_analysis`` passes no ρ). A line fit
    trades k1 against k2 (ρ is often below −0.99), so without ρ σ(r) is
    overstated several times where the two terms cancel and the check errs
    towards not flagging. With ρ, on real photos (``bench/lensfun_check.py``),
    forged claims are flagged 5× as often (54 against 11 % at distortion-5),
    but so are 2 of 38 genuine photos:
    their estimates state less uncertainty than their error, and an accusation
    resting on that is worse than a missed one. Passing ρ waits until the stated
    uncertainty holds on real photos.
    """
    if not half_diagonal_px > 0:
        raise ValueError("half_diagonal_px: must be > 0")
    lens_k1, lens_k2 = lensfun_k
    delta_k1, delta_k2 = k1 - lens_k1, k2 - lens_k2
    r = worst_radius(delta_k1, delta_k2)
    difference_px = abs(delta_k1 * r**3 + delta_k2 * r**5) * half_diagonal_px
    sigma = displacement_std(r, k1_std, k2_std, k1_k2_correlation)
    tolerance_px = (sigmas * sigma * half_diagonal_px
                    + relative_floor * max_displacement(lens_k1, lens_k2) * half_diagonal_px
                    + absolute_floor_px)
    return LensfunAgreement(r, difference_px, tolerance_px)
