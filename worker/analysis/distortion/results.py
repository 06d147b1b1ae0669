"""The estimator's answers: a measured distortion (truthy) or a failure with its
reason (falsy), and the lines behind either (SPEC section 2 ``distortion`` object)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from lensprint.worker.analysis.versions import DISTORTION_VERSION


@dataclass(frozen=True)
class LineSupport:
    """What the kept lines cover: the evidence behind (or missing from) an estimate.

    Attributes
    ----------
    n_lines : int
        Straight segments used.
    total_line_length_px : float
        Sum of their lengths.
    max_radius : float
        Largest radius reached by their points, half-diagonals.
    """

    n_lines: int
    total_line_length_px: float
    max_radius: float


@dataclass(frozen=True)
class DistortionEstimate:
    """A measured radial distortion (truthy).

    Attributes
    ----------
    k1, k2 : float
        SPEC section 1 coefficients.
    k1_std, k2_std : float
        One-sigma uncertainties (cluster-robust, segments as clusters).
    k1_k2_correlation : float
        Correlation of the k1 and k2 errors (they are strongly anti-correlated).
    support : LineSupport
    residual_px : float
        RMS distance of the undistorted edge points to their lines.
    worst_radius_std_px : float
        One-sigma uncertainty of the displacement k1 r^3 + k2 r^5 at the radius in
        [0, 1] where it is largest, in pixels (from the full k1/k2 covariance).
    n_iterations : int
        Re-cut/refit rounds run.
    covered_radius_std_px : float
        The same, over the radii the lines cover (0 <= r <= ``max_radius``): the
        uncertainty of what was measured.
    corner_displacement_px : float
        (k1 + k2) x half-diagonal: the displacement at the corner, pixels.
    corner_displacement_std_px : float
        Its one-sigma uncertainty (covariance propagated).
    corner_extrapolated : bool
        True when no line reaches ``covered_fraction_corner`` of the half-diagonal:
        the corner value then rests on the r^3/r^5 model, not on lines there.
    version : str
    """

    k1: float
    k2: float
    k1_std: float
    k2_std: float
    k1_k2_correlation: float
    support: LineSupport
    residual_px: float
    worst_radius_std_px: float
    n_iterations: int
    covered_radius_std_px: float = math.nan
    corner_displacement_px: float = math.nan
    corner_displacement_std_px: float = math.nan
    corner_extrapolated: bool = True
    version: str = DISTORTION_VERSION
    status: Literal["ok"] = field(default="ok", init=False)

    def __bool__(self) -> bool:
        return True

    def to_json(self) -> dict:
        """SPEC section 2 ``distortion`` object."""
        return {
            "status": self.status,
            "k1": self.k1,
            "k2": self.k2,
            "k1_std": self.k1_std,
            "k2_std": self.k2_std,
            "n_lines": self.support.n_lines,
            "residual_px": self.residual_px,
            "total_line_length_px": self.support.total_line_length_px,
            "max_radius": self.support.max_radius,
            "k1_k2_correlation": self.k1_k2_correlation,
            "worst_radius_std_px": self.worst_radius_std_px,
            "covered_radius_std_px": self.covered_radius_std_px,
            "corner_displacement_px": self.corner_displacement_px,
            "corner_displacement_std_px": self.corner_displacement_std_px,
            "corner_extrapolated": self.corner_extrapolated,
            "reason": None,
            "version": self.version,
        }


@dataclass(frozen=True)
class FailedEstimate:
    """No distortion could be measured (falsy); k1 and k2 are None, never 0.0.

    Attributes
    ----------
    status : {"insufficient_lines", "failed"}
        ``insufficient_lines``: the image lacks the lines that determine k;
        ``failed``: the estimator itself could not complete.
    reason : str
    support : LineSupport
        The lines that were found, for the record.
    version : str
    """

    status: Literal["insufficient_lines", "failed"]
    reason: str
    support: LineSupport
    version: str = DISTORTION_VERSION

    k1 = None
    k2 = None
    k1_std = None
    k2_std = None
    residual_px = None

    def __bool__(self) -> bool:
        return False

    def to_json(self) -> dict:
        """SPEC section 2 ``distortion`` object, with null coefficients."""
        return {
            "status": self.status,
            "k1": None,
            "k2": None,
            "k1_std": None,
            "k2_std": None,
            "n_lines": self.support.n_lines,
            "residual_px": None,
            "total_line_length_px": self.support.total_line_length_px,
            "max_radius": self.support.max_radius,
            "k1_k2_correlation": None,
            "worst_radius_std_px": None,
            "covered_radius_std_px": None,
            "corner_displacement_px": None,
            "corner_displacement_std_px": None,
            "corner_extrapolated": None,
            "reason": self.reason,
            "version": self.version,
        }


NO_SUPPORT = LineSupport(n_lines=0, total_line_length_px=0.0, max_radius=0.0)
