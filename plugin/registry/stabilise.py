"""Classifier coordinates for the measured features: what the SVM sees.

The RBF kernel on standardised columns treats every direction alike, so two
measurements enter in coordinates where that is roughly true:

* **Distortion.**  The estimator's k1 and k2 errors are strongly anticorrelated
  (about -0.9 on the simulated benchmark, -0.6 to -1.0 on real photos: a line's
  bend can be explained by either term), while the radial displacement they
  predict within the radius the lines cover is well determined.  The columns are
  the relative radial displacement Δr/r = k1 r² + k2 r⁴ (SPEC §1's normalised
  radius) at r = 1 and r = 1/2.  Raw k would carry, at r = 1, the extrapolation
  of a photo whose lines stop at r = 0.6 (realdev: one Canon A10 photo gives
  Δr/r(1) = 0.17 where its camera's others give 0.03) as confidently as a
  measurement.  So k enters as its posterior mean under the population of real
  lenses (`LENS_PRIOR_MEAN`, `LENS_PRIOR_COVARIANCE`: lensfun's calibrations of
  every fixed-lens camera it knows), given the photo's stated covariance from
  k1_std, k2_std and k1_k2_correlation (Gaussian conditioning, e.g. Bishop 2006,
  *Pattern Recognition and Machine Learning*, §2.3.3): the combination the lines
  measured is kept, the one they did not (the curve beyond the covered radius)
  is drawn towards what real lenses do, in proportion to its uncertainty.  A
  measurement stated without uncertainty (a simulator's true k) is kept as it
  is.  `displacement_coordinates` also returns each column's posterior standard
  deviation, and `covered_displacement_std` the stated uncertainty of the
  displacement within the covered radius: data a fusion can weight by.
  Measured against the raw-k displacements (bench/registry_distortion.py, the
  same splits; no parameter was chosen, the prior is lensfun's): realdev, 5
  references per camera, ``distortion`` 45.3 % -> 47.8 %, ``all`` 83.0 % ->
  83.9 % (Kharrazi alone 83.9 %); a simulated zoom set (``--zoom-profiles``, 20
  references) 48.8 % -> 49.6 % and 64.2 % -> 65.0 %.  On realdev the stated
  uncertainty tracks how atypical a photo's k is for its camera (Spearman 0.41
  over 74 photos), so it is worth weighting by.  The zoom profiles and lensfun
  check keep k1, k2 themselves.
* **Kharrazi statistics.** Many of them are scale quantities spanning one to
  three orders of magnitude over ordinary photographs (errors, energy ratios,
  wavelet magnitudes) or correlations crowding at 1; standardising them raw
  lets a few images set the scale.  Positive scale quantities enter as their
  logarithm, correlations as Fisher's z = atanh(r) (Fisher 1915), the normalised
  cross-correlation with its denoised copy (≈ 1 - 1e-4) as log(1 - r); levels
  (means, neighbour centroids) stay linear.  Each transform is monotonic, so
  nothing is lost; floors keep degenerate images (a constant image has zero
  errors and defined correlations, see ``worker.analysis.kharrazi``) finite.

Measured on the identification benchmark (bench/results/identify.json) against
raw columns: Kharrazi-only accuracy on five cameras rose from 72 % to 81 % and
distortion with zoom profiles came closer to the bound set by the true k.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import lru_cache

import numpy as np

#: Normalised radii at which the distortion columns give Δr/r.
DISPLACEMENT_RADII = (1.0, 0.5)
DISPLACEMENT_COLUMNS = ("displacement_r1", "displacement_r0.5")
#: What the distortion columns are; stored with each model (`training`), which a
#: model of other coordinates cannot score.
DISTORTION_COORDINATES = "displacement at r = 1, 0.5 of the lensfun-prior posterior k"

#: Mean and covariance of SPEC §1 (k1, k2) over real lenses: every calibrated
#: focal length of every fixed-lens camera in lensfun's database (425 cameras,
#: 3822 calibrations, converted for a 4:3 frame), recomputed by
#: ``python bench/distortion_prior.py`` (bench/results/distortion_prior.json).
LENS_PRIOR_MEAN = (0.009183, 0.000666)
LENS_PRIOR_COVARIANCE = ((0.004418, -0.001278), (-0.001278, 0.000759))
#: Radii sampled for the largest displacement uncertainty within the covered radius.
_COVERED_SAMPLES = 101

#: Smallest value a logarithm sees: below any real measurement (the smallest
#: HVS error on photographs is ~1e-9), above float underflow.
LOG_FLOOR = 1e-30
#: |r| is clipped here before atanh; z stays below 15.
CORRELATION_CLIP = 1.0 - 1e-12

_LINEAR = "linear"
_LOG = "log"
_FISHER_Z = "atanh"
_LOG_ONE_MINUS = "log1m"


@lru_cache(maxsize=256)  # asked once per feature per image when tables are built
def _kind(name: str) -> str:
    """Transform of one Kharrazi feature, from the naming scheme of
    ``worker.analysis.kharrazi.FEATURE_NAMES``; names outside that scheme (as in
    a registry trained on other statistics) stay linear."""
    if name == "iqm_normalised_cross_correlation":
        return _LOG_ONE_MINUS
    if name.endswith("_correlation") and not name.startswith("iqm_"):
        return _FISHER_Z
    if name.endswith(("_energy_ratio", "_mean_abs_level")) or name.startswith("iqm_"):
        return _LOG
    return _LINEAR


def kharrazi_column_name(name: str) -> str:
    """Column name of a transformed feature, e.g. ``log iqm_mean_square_error_level2``."""
    kind = _kind(name)
    return name if kind == _LINEAR else f"{kind} {name}"


def kharrazi_columns(names: Sequence[str]) -> tuple[str, ...]:
    """Column names for Kharrazi features in `names` order."""
    return tuple(kharrazi_column_name(n) for n in names)


def stabilised_kharrazi(values: Mapping[str, float], names: Sequence[str]) -> list[float]:
    """The features of one image in classifier coordinates, in `names` order.

    A missing feature gives NaN (the group is then absent for that image).
    """
    out = []
    for name in names:
        x = float(values.get(name, np.nan))
        kind = _kind(name)
        if kind == _LOG:
            x = float(np.log(max(x, LOG_FLOOR))) if np.isfinite(x) else np.nan
        elif kind == _LOG_ONE_MINUS:
            x = float(np.log(max(1.0 - x, LOG_FLOOR))) if np.isfinite(x) else np.nan
        elif kind == _FISHER_Z:
            x = float(np.arctanh(np.clip(x, -CORRELATION_CLIP, CORRELATION_CLIP)))
        out.append(x)
    return out


def relative_displacements(k1: float, k2: float) -> tuple[float, ...]:
    """Δr/r = k1 r² + k2 r⁴ at each of `DISPLACEMENT_RADII`."""
    return tuple(k1 * r**2 + k2 * r**4 for r in DISPLACEMENT_RADII)


def measurement_covariance(
    k1_std: float | None, k2_std: float | None, k1_k2_correlation: float | None
) -> np.ndarray | None:
    """The stated 2×2 covariance of (k1, k2), or None when no std is stated.

    A missing correlation counts as 0 (the diagonal is what is stated).
    """
    if k1_std is None or k2_std is None:
        return None
    s1, s2 = float(k1_std), float(k2_std)
    if not (np.isfinite(s1) and np.isfinite(s2)) or s1 < 0 or s2 < 0:
        return None
    rho = 0.0 if k1_k2_correlation is None or not np.isfinite(k1_k2_correlation) else float(
        np.clip(k1_k2_correlation, -1.0, 1.0))
    return np.array([[s1 * s1, rho * s1 * s2], [rho * s1 * s2, s2 * s2]])


def posterior_k(k1: float, k2: float, covariance: np.ndarray | None
                ) -> tuple[np.ndarray, np.ndarray]:
    """(k1, k2) conditioned on the lens prior: posterior mean and covariance.

    With prior N(μ, Λ) and a measurement k̂ with error covariance S, the
    posterior mean is μ + Λ (Λ + S)⁻¹ (k̂ - μ) and its covariance
    Λ - Λ (Λ + S)⁻¹ Λ.  Without a stated covariance k̂ is returned exactly
    (zero covariance).

    Parameters
    ----------
    k1, k2 : float
        Measured coefficients (SPEC §1).
    covariance : numpy.ndarray or None
        2×2 stated covariance (`measurement_covariance`).

    Returns
    -------
    mean, covariance : numpy.ndarray
        Shapes (2,) and (2, 2).
    """
    k = np.array([k1, k2], dtype=float)
    if covariance is None:
        return k, np.zeros((2, 2))
    prior_mean = np.asarray(LENS_PRIOR_MEAN)
    prior = np.asarray(LENS_PRIOR_COVARIANCE)
    gain = prior @ np.linalg.inv(prior + covariance)
    mean = prior_mean + gain @ (k - prior_mean)
    posterior = prior - gain @ prior
    return mean, (posterior + posterior.T) / 2


def _displacement_basis() -> np.ndarray:
    """Rows mapping (k1, k2) to Δr/r at `DISPLACEMENT_RADII`."""
    return np.array([[r**2, r**4] for r in DISPLACEMENT_RADII])


def displacement_coordinates(
    k1: float, k2: float, covariance: np.ndarray | None
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The distortion columns of one photo and their posterior standard deviations.

    Parameters
    ----------
    k1, k2 : float
    covariance : numpy.ndarray or None
        Stated covariance of (k1, k2); None keeps k as measured (std 0).

    Returns
    -------
    values, stds : tuple of float
        Δr/r of the posterior mean k at each of `DISPLACEMENT_RADII`, and the
        standard deviation of each under the posterior covariance.
    """
    mean, posterior = posterior_k(k1, k2, covariance)
    basis = _displacement_basis()
    stds = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", basis, posterior, basis), 0.0))
    return tuple(float(v) for v in basis @ mean), tuple(float(v) for v in stds)


def covered_displacement_std(covariance: np.ndarray | None,
                             covered_radius: float | None) -> float:
    """The stated uncertainty of the photo's displacement curve where its lines are.

    The largest one-sigma uncertainty of the displacement k1 r³ + k2 r⁵ (in
    half-diagonals, SPEC §1) over 0 <= r <= `covered_radius`, from the stated
    covariance: the estimator's ``covered_radius_std_px`` divided by the half
    diagonal, so comparable across image sizes.

    Parameters
    ----------
    covariance : numpy.ndarray or None
    covered_radius : float or None
        Largest radius the lines reach (``max_radius``); None: the whole frame.

    Returns
    -------
    float
        NaN when no covariance is stated.
    """
    if covariance is None:
        return float("nan")
    reach = 1.0 if covered_radius is None or not np.isfinite(covered_radius) else float(
        np.clip(covered_radius, 0.0, 1.0))
    radii = np.linspace(0.0, reach, _COVERED_SAMPLES)
    basis = np.column_stack([radii**3, radii**5])
    variance = np.einsum("ij,jk,ik->i", basis, covariance, basis)
    return float(np.sqrt(max(float(variance.max()), 0.0)))
