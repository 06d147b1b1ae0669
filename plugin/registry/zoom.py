"""Zoom intervals (SPEC §1) and per-interval distortion statistics.

A camera's focal range, as seen in its enrollment images' EXIF FocalLength, is
split into N equal intervals; interval 1 is the widest (shortest focal length).
An interval is never narrower than `MIN_INTERVAL_WIDTH_FRACTION` of the shortest
focal length: reference shots all taken at one zoom position differ only by EXIF
rounding and focus breathing (7.816-7.856 mm on one real enrollment), and five
0.01 mm "intervals" of one or two shots each would be noise, not zoom positions;
such an enrollment, like a fixed lens, has one interval.
Radial distortion changes with focal length (Choi et al. 2006, §3), so each
interval keeps its own mean and covariance of (k1, k2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

DEFAULT_N_INTERVALS = 5

# EXIF FocalLength is a rational that cameras round (often to 0.1 mm or to the
# nearest 1/8 mm), so a focal a hair outside the enrolled range is the same zoom
# position, not a new one.
FOCAL_ROUNDING_TOLERANCE_MM = 0.05
# Narrowest zoom interval, as a fraction of the shortest enrolled focal length
# (a 3x zoom from 7.8 mm keeps its 5 intervals of 3.1 mm; 29-30 mm is one interval).
MIN_INTERVAL_WIDTH_FRACTION = 0.1


@dataclass(frozen=True)
class ZoomRange:
    """A camera's focal range split into equal intervals.

    Attributes
    ----------
    min_focal_mm, max_focal_mm : float
        Shortest and longest EXIF focal length seen at enrollment.
    n_intervals : int
        Number of intervals; 1 when the range is a single focal length.
    """

    min_focal_mm: float
    max_focal_mm: float
    n_intervals: int

    def __post_init__(self) -> None:
        if not (np.isfinite(self.min_focal_mm) and np.isfinite(self.max_focal_mm)):
            raise ValueError("min_focal_mm, max_focal_mm: must be finite")
        if not 0 < self.min_focal_mm <= self.max_focal_mm:
            raise ValueError("min_focal_mm, max_focal_mm: need 0 < min <= max")
        if self.n_intervals < 1:
            raise ValueError("n_intervals: must be >= 1")
        if self.min_focal_mm == self.max_focal_mm and self.n_intervals != 1:
            raise ValueError("n_intervals: a single focal length has exactly 1 interval")

    @classmethod
    def from_focal_lengths(
        cls, focal_lengths_mm: Sequence[float | None], n_intervals: int = DEFAULT_N_INTERVALS
    ) -> ZoomRange | None:
        """Range of the focal lengths seen at enrollment (None entries ignored).

        Parameters
        ----------
        focal_lengths_mm : sequence of float or None
        n_intervals : int
            Requested number of intervals; fewer when the intervals would be
            narrower than `MIN_INTERVAL_WIDTH_FRACTION` of the shortest focal
            length (1 for a fixed focal length).

        Returns
        -------
        ZoomRange or None
            None when no image carried a usable focal length.
        """
        values = np.array(
            [f for f in focal_lengths_mm if f is not None and np.isfinite(f) and f > 0],
            dtype=float,
        )
        if values.size == 0:
            return None
        low, high = float(values.min()), float(values.max())
        fitting = int(np.floor((high - low) / (MIN_INTERVAL_WIDTH_FRACTION * low) + 1e-9))
        intervals = max(1, min(n_intervals, fitting))
        return cls(low, high, intervals)

    @property
    def width_mm(self) -> float:
        """Width of one interval in mm (0 for a fixed focal length)."""
        return (self.max_focal_mm - self.min_focal_mm) / self.n_intervals

    def edges_mm(self) -> tuple[float, ...]:
        """The n_intervals + 1 interval edges, widest first."""
        return tuple(
            float(e)
            for e in np.linspace(self.min_focal_mm, self.max_focal_mm, self.n_intervals + 1)
        )

    def contains(self, focal_mm: float) -> bool:
        """Whether `focal_mm` lies in the enrolled range (within EXIF rounding)."""
        return (
            self.min_focal_mm - FOCAL_ROUNDING_TOLERANCE_MM
            <= focal_mm
            <= self.max_focal_mm + FOCAL_ROUNDING_TOLERANCE_MM
        )

    def interval_of(self, focal_mm: float | None) -> int | None:
        """1-based interval of a focal length; interval 1 is the widest.

        Intervals are half-open ``[lo, hi)`` except the last, which includes the
        longest focal length.

        Parameters
        ----------
        focal_mm : float or None

        Returns
        -------
        int or None
            None when `focal_mm` is None, not finite, or outside the enrolled range
            by more than `FOCAL_ROUNDING_TOLERANCE_MM` (the image is then scored
            against all intervals: an unseen zoom position has no distortion
            statistics of its own; ``focal_out_of_range`` is raised only when the
            camera's lens cannot reach that focal length at all, see scoring).
        """
        if focal_mm is None or not np.isfinite(focal_mm) or not self.contains(focal_mm):
            return None
        if self.n_intervals == 1:
            return 1
        # The epsilon puts a focal length printed as an edge value (14.04 mm) on
        # the edge's upper side despite binary rounding of the division.
        position = (focal_mm - self.min_focal_mm) / self.width_mm + 1e-9
        return int(np.clip(np.floor(position), 0, self.n_intervals - 1)) + 1

    def intervals_to_score(self, focal_mm: float | None) -> tuple[int, ...]:
        """Intervals an image is scored against (SPEC §1): its own interval, or all
        intervals when its focal length is missing or out of range."""
        interval = self.interval_of(focal_mm)
        if interval is None:
            return tuple(range(1, self.n_intervals + 1))
        return (interval,)


@dataclass(frozen=True)
class DistortionStats:
    """Distortion statistics of one zoom interval of one camera.

    Attributes
    ----------
    interval : int
        1-based zoom interval.
    count : int
        Number of images with measured k1, k2.
    mean_k1, mean_k2 : float
        Mean distortion coefficients (SPEC §1 convention, dimensionless).
    covariance : tuple of tuple of float
        2×2 sample covariance of (k1, k2); None with fewer than 2 images.
    """

    interval: int
    count: int
    mean_k1: float
    mean_k2: float
    covariance: tuple[tuple[float, float], tuple[float, float]] | None


def distortion_stats_by_interval(
    zoom_range: ZoomRange | None,
    focal_lengths_mm: Sequence[float | None],
    k1: Sequence[float | None],
    k2: Sequence[float | None],
) -> dict[int, DistortionStats]:
    """Per-interval mean and covariance of (k1, k2) of a camera's enrollment images.

    Images without a measured k, or whose focal length falls in no interval, do
    not contribute. Without a zoom range (no EXIF focal length at all) every
    measured image counts towards interval 1.

    Parameters
    ----------
    zoom_range : ZoomRange or None
    focal_lengths_mm, k1, k2 : sequences of equal length

    Returns
    -------
    dict
        Interval number to `DistortionStats`, only for intervals with images.
    """
    if not len(focal_lengths_mm) == len(k1) == len(k2):
        raise ValueError("focal_lengths_mm, k1, k2: must have equal lengths")
    grouped: dict[int, list[tuple[float, float]]] = {}
    for focal, a, b in zip(focal_lengths_mm, k1, k2, strict=True):
        if a is None or b is None:
            continue
        interval = 1 if zoom_range is None else zoom_range.interval_of(focal)
        if interval is None:
            continue
        grouped.setdefault(interval, []).append((float(a), float(b)))
    stats = {}
    for interval, pairs in sorted(grouped.items()):
        values = np.asarray(pairs)
        covariance = None
        if len(pairs) >= 2:
            c = np.cov(values, rowvar=False)
            covariance = ((float(c[0, 0]), float(c[0, 1])), (float(c[1, 0]), float(c[1, 1])))
        stats[interval] = DistortionStats(
            interval=interval,
            count=len(pairs),
            mean_k1=float(values[:, 0].mean()),
            mean_k2=float(values[:, 1].mean()),
            covariance=covariance,
        )
    return stats
