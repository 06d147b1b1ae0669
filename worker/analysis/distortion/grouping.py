"""Pieces of one straight line, however far apart, grouped into one constraint.

A cornice cut by ten windows, a roof line behind a tree, a floor joint interrupted
by furniture: in the picture these are many short edge pieces, each too short to
show the lens's curvature, together the longest evidence in the frame.  Under the
current distortion hypothesis (the points already undistorted by the estimate of
the last round) the pieces of one 3-D line lie on one image line; pieces whose
lines agree in direction and offset are grouped, whatever the gap between them,
and a group counts as one segment of the fit.  This is the iterated form of the
line-and-distortion grouping of M. Alemán-Flores, L. Alvarez, L. Gomez,
D. Santana-Cedrés, "Automatic lens distortion correction using one-parameter
division models", IPOL 4, 2014, doi:10.5201/ipol.2014.106 (there by a Hough vote
over a distortion grid; here by re-grouping after each fit, as Devernay & Faugeras
2001 re-cut their chains).

A group is only kept joined if every point of it lies within the tolerance of the
group's least-squares line: curves (arches, foliage) do not pass, whatever their
length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from lensprint.worker.analysis.distortion.segments import (
    Segments,
    component_labels,
    grouped_lines,
    ranges_to_index,
    worst_line_distance,
)


def group_distant_collinear(
    points_px: np.ndarray, segments: Segments, *, max_angle_rad: float,
    tolerance_px: float,
) -> Segments:
    """Join segments that lie on one straight line, at any distance along it.

    Parameters
    ----------
    points_px : ndarray, shape (n, 2)
        Chain points in the geometry where straightness is judged (undistorted by
        the current estimate).
    segments : Segments
        Candidate segments (each already straight within ``tolerance_px``).
    max_angle_rad : float
        Largest direction difference of two segments joined.
    tolerance_px : float
        Largest distance of a segment's ends from the other's line, and of any point
        of a joined group from the group's line.

    Returns
    -------
    Segments
        Joined groups first, then the segments that stayed alone, each group's
        points in their original order.

    Notes
    -----
    Two segments overlapping along the line are not joined: they are two edges
    seen side by side (the two borders of a thin ridge, a double edge), not two
    pieces of one.
    """
    n = segments.n_segments
    if n < 2:
        return segments
    seg = segments.segment_id()
    pts = points_px[segments.point_index]
    starts = segments.bounds[:-1]
    lines = _SegmentLines.of(pts, seg, starts, n)
    centroid, direction, normal = lines.centroid, lines.direction, lines.normal
    lo, hi, head, tail = lines.lo, lines.hi, lines.head, lines.tail
    pairs = _candidate_pairs(lines.angle, lines.offset, centroid, max_angle_rad, tolerance_px)
    group = np.arange(n)
    if len(pairs):
        a, b = pairs[:, 0], pairs[:, 1]
        # The tests one after another, each on the pairs the last one kept (the
        # direction test, the cheapest, drops most).
        cross = np.abs(direction[a, 0] * direction[b, 1] - direction[a, 1] * direction[b, 0])
        parallel = cross < np.sin(max_angle_rad)
        a, b = a[parallel], b[parallel]
        # Both ends of each within the tolerance of the other's line.
        off = np.maximum.reduce([
            _distance(head[b], centroid[a], normal[a]), _distance(tail[b], centroid[a], normal[a]),
            _distance(head[a], centroid[b], normal[b]), _distance(tail[a], centroid[b], normal[b]),
        ])
        a, b = a[off < tolerance_px], b[off < tolerance_px]
        # Extents along a's direction must not overlap (beyond the tolerance).
        b_lo = np.einsum("ij,ij->i", head[b] - centroid[a], direction[a])
        b_hi = np.einsum("ij,ij->i", tail[b] - centroid[a], direction[a])
        b_min, b_max = np.minimum(b_lo, b_hi), np.maximum(b_lo, b_hi)
        apart = (b_min >= hi[a] - tolerance_px) | (b_max <= lo[a] + tolerance_px)
        if np.any(apart):
            group = component_labels(n, a[apart], b[apart])
    size = np.bincount(group, minlength=n)
    joined = size[group] > 1
    if np.any(joined):
        joined &= ~_bent_groups(pts, seg, group, joined, tolerance_px)
    label = np.where(joined, group, n + np.arange(n))
    order = np.lexsort((np.arange(n), label))
    ordered = label[order]
    begins = np.concatenate(([True], ordered[1:] != ordered[:-1]))
    lengths = np.diff(segments.bounds)[order]
    point_index = segments.point_index[ranges_to_index(starts[order], starts[order]
                                                       + lengths)]
    piece_start = np.concatenate(([0], np.cumsum(lengths)))
    bounds = np.append(piece_start[:-1][begins], piece_start[-1]).astype(np.int64)
    return Segments(point_index, bounds)


def pair_parallel_twins(
    points_px: np.ndarray, segments: Segments, *, max_angle_rad: float,
    max_separation_px: float,
) -> np.ndarray:
    """Cluster label of every segment: twins (the two borders of one thin ridge, a
    double edge) share one.

    A cornice, mullion or cable 1-4 px wide gives two parallel edges side by side.
    Both are straight and both are fitted, but they are one scene line: their
    errors (the line's own bend, its blur, its JPEG blocks) are shared, so for the
    uncertainty of k they must count as one cluster, not two (C. Steger, "An
    unbiased detector of curvilinear structures", IEEE PAMI 20(2), 1998,
    doi:10.1109/34.659930, treats such a ridge as one centre line).

    Parameters
    ----------
    points_px : ndarray, shape (n, 2)
    segments : Segments
    max_angle_rad : float
        Largest direction difference of twins.
    max_separation_px : float
        Largest distance between the twins' lines (the ridge width).

    Returns
    -------
    ndarray of int, shape (n_segments,)
        Labels 0 .. n_clusters - 1.
    """
    n = segments.n_segments
    if n < 2:
        return np.arange(n)
    seg = segments.segment_id()
    pts = points_px[segments.point_index]
    lines = _SegmentLines.of(pts, seg, segments.bounds[:-1], n)
    pairs = _candidate_pairs(lines.angle, lines.offset, lines.centroid, max_angle_rad,
                             max_separation_px)
    if len(pairs) == 0:
        return np.arange(n)
    a, b = pairs[:, 0], pairs[:, 1]
    cross = np.abs(lines.direction[a, 0] * lines.direction[b, 1]
                   - lines.direction[a, 1] * lines.direction[b, 0])
    separation = _distance(lines.centroid[b], lines.centroid[a], lines.normal[a])
    # Overlap along a's direction, at least half of the shorter one.
    b_ends = np.column_stack([
        np.einsum("ij,ij->i", lines.head[b] - lines.centroid[a], lines.direction[a]),
        np.einsum("ij,ij->i", lines.tail[b] - lines.centroid[a], lines.direction[a])])
    overlap = (np.minimum(lines.hi[a], b_ends.max(axis=1))
               - np.maximum(lines.lo[a], b_ends.min(axis=1)))
    shorter = np.minimum(lines.hi[a] - lines.lo[a], lines.hi[b] - lines.lo[b])
    twin = ((cross < np.sin(max_angle_rad)) & (separation <= max_separation_px)
            & (overlap >= 0.5 * shorter))
    if not np.any(twin):
        return np.arange(n)
    return component_labels(n, a[twin], b[twin])


@dataclass(frozen=True)
class _SegmentLines:
    """Each segment's least-squares line and extent along it.

    ``angle`` is the direction taken in [0, pi), ``offset`` the signed distance of
    the line from the origin with the normal that goes with that direction.
    """

    centroid: np.ndarray
    direction: np.ndarray
    normal: np.ndarray
    angle: np.ndarray
    offset: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    head: np.ndarray
    tail: np.ndarray

    @classmethod
    def of(cls, pts: np.ndarray, seg: np.ndarray, starts: np.ndarray,
           n: int) -> _SegmentLines:
        centroid, direction = grouped_lines(pts, seg, n)
        normal = np.column_stack([-direction[:, 1], direction[:, 0]])
        # A direction turned by pi turns the normal too: the offset changes sign.
        raw_angle = np.arctan2(direction[:, 1], direction[:, 0])
        turned = raw_angle < 0
        angle = np.where(turned, raw_angle + np.pi, raw_angle)
        offset = np.einsum("ij,ij->i", normal, centroid) * np.where(turned, -1.0, 1.0)
        along = np.einsum("ij,ij->i", pts - centroid[seg], direction[seg])
        lo = np.minimum.reduceat(along, starts)
        hi = np.maximum.reduceat(along, starts)
        return cls(centroid, direction, normal, angle, offset, lo, hi,
                   centroid + lo[:, None] * direction, centroid + hi[:, None] * direction)


def _candidate_pairs(angle: np.ndarray, offset: np.ndarray, centroid: np.ndarray,
                     max_angle_rad: float, tolerance_px: float) -> np.ndarray:
    """Pairs (a < b) whose (direction, offset) lie close enough to be checked.

    The offset of a line is measured from the image origin, so two nearly parallel
    pieces of one line differ in offset by up to their distance times the angle:
    the search box in offset is widened by the largest such term.
    """
    n = len(angle)
    extent = float(np.ptp(centroid[:, 0]) + np.ptp(centroid[:, 1]) + 1.0)
    offset_scale = tolerance_px + extent * np.sin(max_angle_rad)
    # Directions wrap at pi: a line at angle pi - e is the line at -e with the
    # opposite normal.
    wrap = angle > np.pi - max_angle_rad
    coords = np.column_stack([angle / max_angle_rad, offset / offset_scale])
    extra = np.column_stack([(angle[wrap] - np.pi) / max_angle_rad,
                             -offset[wrap] / offset_scale])
    index = np.concatenate([np.arange(n), np.flatnonzero(wrap)])
    found = cKDTree(np.concatenate([coords, extra])).query_pairs(np.sqrt(2.0),
                                                                 output_type="ndarray")
    if len(found) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if not wrap.any():
        # No copies: query_pairs lists each pair once, i < j.  The callers only
        # join pairs into connected components, so their order does not matter.
        return found.astype(np.int64, copy=False)
    a, b = index[found[:, 0]], index[found[:, 1]]
    distinct = a != b
    low = np.minimum(a[distinct], b[distinct]).astype(np.int64)
    high = np.maximum(a[distinct], b[distinct]).astype(np.int64)
    # One integer key per pair: a 1-D unique sorts far faster than rows (axis=0).
    key = np.unique(low * n + high)
    return np.column_stack([key // n, key % n])


def _distance(point: np.ndarray, on_line: np.ndarray, normal: np.ndarray) -> np.ndarray:
    return np.abs(np.einsum("ij,ij->i", point - on_line, normal))


def _bent_groups(pts: np.ndarray, seg: np.ndarray, group: np.ndarray, joined: np.ndarray,
                 tolerance_px: float) -> np.ndarray:
    """Per segment: whether its joined group leaves the tolerance of its own line."""
    member = joined[seg]
    # Compact group numbers per segment, then per point (no sort of the points).
    _, segment_label = np.unique(np.where(joined, group, -1), return_inverse=True)
    segment_label = segment_label.reshape(-1) - (0 if joined.all() else 1)
    label = segment_label[seg[member]]
    n_groups = int(label.max()) + 1
    worst = worst_line_distance(pts[member], label, n_groups)
    bent_points = np.zeros(len(seg), dtype=bool)
    bent_points[member] = (worst > tolerance_px)[label]
    bent = np.zeros(len(group), dtype=bool)
    bent[seg[bent_points]] = True
    return bent
