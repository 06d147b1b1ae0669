"""Classifier coordinates for the measured features: what the SVM sees.

The RBF kernel on standardised columns treats every direction alike, so two
measurements enter in coordinates where that is roughly true:

* **Distortion.** The estimator's k1 and k2 errors are strongly anticorrelated
  (about -0.9 on the simulated benchmark: a line's bend can be explained by
  either term), while the radial displacement they predict near the middle of
  the field is well determined.  The columns are therefore the relative radial
  displacement Δr/r = k1 r² + k2 r⁴ (SPEC §1's normalised radius) at r = 1 and
  r = 1/2, a fixed linear change of basis: the same information, with the
  well-measured combination on its own axis.  The zoom profiles and lensfun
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
