"""Zoom intervals (SPEC §1) and per-interval distortion statistics.

A camera's focal range is split into N equal intervals; interval 1 is the widest
(shortest focal length).  The range is the lens's real one where lensfun knows
the camera's fixed lens (`ZoomRange.for_camera`), else the range of the EXIF
FocalLength seen in its enrollment images.  An interval is never narrower than
`MIN_INTERVAL_WIDTH_FRACTION` of the shortest focal length: reference shots all
taken at one zoom position differ only by EXIF rounding and focus breathing
(7.816-7.856 mm on one real enrollment), and five 0.01 mm "intervals" of one or
two shots each would be noise, not zoom positions; such an enrollment, like a
fixed lens, has one interval.

Radial distortion changes with focal length (Choi et al. 2006, §3), so each
interval keeps its own mean and covariance of (k1, k2) when it has at least
`MIN_REFERENCES_PER_INTERVAL` measured references; an interval with fewer (a
zoom position the examiner did not photograph, or did once) carries the
camera's pooled statistics over all its references instead, marked ``pooled``
(`interval_profiles`), so that nobody reads one shot's k as that zoom
position's profile.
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
# Measured references an interval needs for statistics of its own: the sample
# covariance of (k1, k2) from two points has rank 1 (an ellipse collapsed to a
# line, as the HTML scatter showed), so three is the least that spans both axes.
MIN_REFERENCES_PER_INTERVAL = 3
# Where the zoom range came from (`ZoomRange.source`).
RANGE_FROM_LENSFUN = "lensfun"
RANGE_FROM_ENROLLMENT = "enrollment"


@dataclass(frozen=True)
class ZoomRange:
    """A camera's focal range split into equal intervals.

    Attributes
    ----------
    min_focal_mm, max_focal_mm : float
        Shortest and longest EXIF focal length seen at enrollment.
    n_intervals : int
        Number of intervals; 1 when the range is a single focal length.
    source : str
        `RANGE_FROM_LENSFUN` (the lens's range in lensfun's database) or
        `RANGE_FROM_ENROLLMENT` (the EXIF focal lengths of the references).
    """

    min_focal_mm: float
    max_focal_mm: float
    n_intervals: int
    source: str = RANGE_FROM_ENROLLMENT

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
        return cls(low, high, _intervals_fitting(low, high, n_intervals))

    @classmethod
    def for_camera(
        cls,
        focal_lengths_mm: Sequence[float | None],
        lens_range_mm: tuple[float, float] | None,
        n_intervals: int = DEFAULT_N_INTERVALS,
    ) -> ZoomRange | None:
        """A camera's zoom range: its lens's real range when known, else the
        enrollment's (issue 17).

        Parameters
        ----------
        focal_lengths_mm : sequence of float or None
            EXIF focal lengths of the camera's reference images.
        lens_range_mm : (float, float) or None
            The fixed lens's (min, max) focal length from lensfun
            (`lensprint.worker.analysis.lensfun_model.fixed_lens_focal_range_mm`),
            None when lensfun does not know the camera (or it takes
            interchangeable lenses).
        n_intervals : int
            Requested number of intervals (fewer when narrower than
            `MIN_INTERVAL_WIDTH_FRACTION` of the shortest focal length).

        Returns
        -------
        ZoomRange or None
            None when no reference carried a focal length (nothing places an
            image in an interval then).  One interval over the enrolled focal
            lengths when they are all one zoom position (a fixed lens, or a zoom
            photographed at one setting: k is known there only).  Otherwise
            lensfun's range split into intervals, extended to cover the
            enrolled focal lengths (EXIF rounding); the enrollment's range when
            lensfun does not know the lens, or when the references lie outside
            its range by more than EXIF rounding (then lensfun matched another
            lens, and the references are what was seen).
        """
        enrolled = cls.from_focal_lengths(focal_lengths_mm, n_intervals)
        if enrolled is None or lens_range_mm is None:
            return enrolled
        lens_low, lens_high = (float(v) for v in lens_range_mm)
        if not (np.isfinite(lens_low) and np.isfinite(lens_high) and 0 < lens_low <= lens_high):
            return enrolled
        inside = (lens_low - FOCAL_ROUNDING_TOLERANCE_MM <= enrolled.min_focal_mm
                  and enrolled.max_focal_mm <= lens_high + FOCAL_ROUNDING_TOLERANCE_MM)
        if not inside:
            return enrolled
        low = min(lens_low, enrolled.min_focal_mm)
        high = max(lens_high, enrolled.max_focal_mm)
        if enrolled.n_intervals == 1:
            # One zoom position enrolled: only a prime lens's own range is known to
            # be that position; a zoom's other positions have no references at all.
            if lens_low == lens_high:
                return cls(low, high, 1, RANGE_FROM_LENSFUN)
            return enrolled
        return cls(low, high, _intervals_fitting(low, high, n_intervals), RANGE_FROM_LENSFUN)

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


def _intervals_fitting(low: float, high: float, requested: int) -> int:
    """`requested`, or fewer so that no interval is narrower than
    `MIN_INTERVAL_WIDTH_FRACTION` of `low`; at least 1."""
    fitting = int(np.floor((high - low) / (MIN_INTERVAL_WIDTH_FRACTION * low) + 1e-9))
    return max(1, min(requested, fitting))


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


@dataclass(frozen=True)
class IntervalProfile:
    """What one zoom interval of a camera holds, and which statistics describe it.

    Attributes
    ----------
    interval : int
        1-based zoom interval.
    n_images : int
        Reference images whose focal length falls in it.
    n_measured : int
        Of them, those with measured k1, k2.
    stats : DistortionStats or None
        The interval's own statistics, or the camera's pooled statistics (all its
        measured references) when `pooled`; None when the camera has no
        measured reference at all.
    pooled : bool
        True when the interval has fewer than `MIN_REFERENCES_PER_INTERVAL`
        measured references, so `stats` are the camera's pooled ones.
    """

    interval: int
    n_images: int
    n_measured: int
    stats: DistortionStats | None
    pooled: bool

    @property
    def pooled_reason(self) -> str | None:
        """Why the interval uses the pooled profile, in words; None when it does not."""
        if not self.pooled:
            return None
        return (f"interval {self.interval} has {self.n_measured} reference(s) with measured k "
                f"(fewer than {MIN_REFERENCES_PER_INTERVAL}): the camera's pooled profile "
                "over all its references is used")


def interval_profiles(
    zoom_range: ZoomRange | None,
    focal_lengths_mm: Sequence[float | None],
    k1: Sequence[float | None],
    k2: Sequence[float | None],
    min_references: int = MIN_REFERENCES_PER_INTERVAL,
) -> list[IntervalProfile]:
    """Every interval of a camera with its statistics, the pooled ones where sparse.

    Parameters
    ----------
    zoom_range : ZoomRange or None
        None (no focal length on any reference) gives one interval.
    focal_lengths_mm, k1, k2 : sequences of equal length
        The camera's reference images.
    min_references : int
        Measured references an interval needs for statistics of its own.

    Returns
    -------
    list of IntervalProfile
        One per interval, widest first.
    """
    own = distortion_stats_by_interval(zoom_range, focal_lengths_mm, k1, k2)
    pooled = distortion_stats_by_interval(None, focal_lengths_mm, k1, k2).get(1)
    n = zoom_range.n_intervals if zoom_range is not None else 1
    placed = [1 if zoom_range is None else zoom_range.interval_of(f) for f in focal_lengths_mm]
    profiles = []
    for interval in range(1, n + 1):
        stats = own.get(interval)
        measured = stats.count if stats else 0
        sparse = measured < min_references
        # With one interval the pooled profile is the interval's own: nothing falls back.
        fallback = sparse and n > 1
        if fallback and pooled is not None:
            stats = DistortionStats(interval, pooled.count, pooled.mean_k1, pooled.mean_k2,
                                    pooled.covariance)
        profiles.append(IntervalProfile(
            interval=interval, n_images=sum(1 for p in placed if p == interval),
            n_measured=measured, stats=stats, pooled=fallback and pooled is not None))
    return profiles
