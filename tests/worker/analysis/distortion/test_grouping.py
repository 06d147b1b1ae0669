"""Tests of the grouping of distant collinear pieces (``distortion.grouping``)."""

from __future__ import annotations

import math

import numpy as np

from lensprint.worker.analysis.distortion.grouping import (
    group_distant_collinear,
    pair_parallel_twins,
)
from lensprint.worker.analysis.distortion.segments import Segments


def _pieces(*polylines: np.ndarray) -> tuple[np.ndarray, Segments]:
    """All points, and one segment per given piece."""
    points = np.concatenate(polylines)
    bounds = np.r_[0, np.cumsum([len(p) for p in polylines])].astype(np.int64)
    return points, Segments(np.arange(len(points), dtype=np.int64), bounds)


def _grouped_count(*pieces: np.ndarray, max_angle_deg: float = 2.0) -> int:
    points, segments = _pieces(*pieces)
    return group_distant_collinear(points, segments, max_angle_rad=math.radians(max_angle_deg),
                                   tolerance_px=1.0).n_segments


def _piece(start: tuple[float, float], stop: tuple[float, float], rng, noise=0.1):
    n = int(math.hypot(stop[0] - start[0], stop[1] - start[1]))
    t = np.linspace(0.0, 1.0, n)[:, None]
    points = np.asarray(start) + t * (np.asarray(stop) - np.asarray(start))
    return points + rng.normal(0.0, noise, points.shape)


def test_a_line_broken_by_windows_becomes_one_segment():
    """Five 60 px pieces of one slanted cornice, 200 px gaps: one constraint."""
    rng = np.random.default_rng(13)
    slope = 0.05
    pieces = [_piece((100 + slope * c, c), (100 + slope * (c + 60), c + 60), rng)
              for c in range(0, 1300, 260)]
    other = _piece((400, 0), (400, 300), rng)  # a parallel line elsewhere stays alone
    points, segments = _pieces(*pieces, other)
    grouped = group_distant_collinear(points, segments, max_angle_rad=math.radians(2.0),
                                      tolerance_px=1.0)
    sizes = sorted(np.diff(grouped.bounds).tolist())
    assert grouped.n_segments == 2
    assert sizes == sorted([sum(len(p) for p in pieces), len(other)])
    # Every point is kept exactly once.
    assert sorted(grouped.point_index.tolist()) == list(range(len(points)))


def test_the_two_borders_of_a_thin_ridge_are_not_one_line():
    """Two overlapping parallel edges 0.8 px apart (a ridge's borders) stay two."""
    rng = np.random.default_rng(14)
    upper = _piece((200.0, 10.0), (200.0, 400.0), rng, noise=0.02)
    lower = _piece((200.8, 10.0), (200.8, 400.0), rng, noise=0.02)
    assert _grouped_count(upper, lower) == 2


def test_pieces_of_an_arch_are_not_joined():
    """Pieces along a circle of 3000 px radius: each is straight within 1 px, together
    they bend by far more, so the joint straightness check keeps them apart."""
    rng = np.random.default_rng(15)
    radius = 3000.0
    arcs = []
    for start in np.radians([80.0, 86.0, 92.0, 98.0]):
        angle = np.linspace(start, start + math.radians(1.5), 80)
        arcs.append(np.column_stack([radius * np.sin(angle), radius * np.cos(angle)])
                    + rng.normal(0.0, 0.05, (80, 2)))
    assert _grouped_count(*arcs, max_angle_deg=6.0) == 4


def test_directions_near_the_wrap_are_compared():
    """A vertical line whose pieces fit angles just below pi and just above 0."""
    rng = np.random.default_rng(16)
    top = _piece((0.0, 300.0), (100.0, 300.02), rng, noise=0.05)
    bottom = _piece((400.0, 300.0), (500.0, 299.98), rng, noise=0.05)
    assert _grouped_count(top, bottom) == 1


def test_the_two_borders_of_a_ridge_are_one_cluster_of_evidence():
    """Borders 2.5 px apart of one cable are twins; a line 40 px away and a piece
    further along the same line (no overlap) are not."""
    rng = np.random.default_rng(17)
    upper = _piece((300.0, 50.0), (310.0, 650.0), rng, noise=0.05)
    lower = _piece((302.5, 60.0), (312.5, 640.0), rng, noise=0.05)
    parallel = _piece((340.0, 50.0), (350.0, 650.0), rng, noise=0.05)
    further = _piece((311.0, 670.0), (316.0, 970.0), rng, noise=0.05)
    points, segments = _pieces(upper, lower, parallel, further)
    cluster = pair_parallel_twins(points, segments, max_angle_rad=math.radians(2.0),
                                  max_separation_px=4.0)
    assert cluster[0] == cluster[1]
    assert len({cluster[0], cluster[2], cluster[3]}) == 3
