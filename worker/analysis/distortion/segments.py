"""Edge chains and straight line segments, after Devernay & Faugeras (2001).

F. Devernay, O. Faugeras, "Straight lines have to be straight", Machine Vision and
Applications 13:14-24, 2001, doi:10.1007/PL00013269, section 3: edge points are
linked into chains, chains are cut where a polygonal approximation puts a vertex
(corners), pieces whose ends are close and aligned are joined (threshold T1), and
short pieces are dropped.

Representation: all points of all chains are rows of one (n, 2) array ordered chain
after chain, with ``bounds`` giving where each chain starts (chain c is
``points[bounds[c]:bounds[c + 1]]``).  Pieces are contiguous index ranges of that
array, so cutting never copies points.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

from lensprint.worker.analysis.distortion.edges import SubpixelEdges


@dataclass(frozen=True)
class EdgeChains:
    """Ordered sub-pixel edge points of every traced chain.

    Attributes
    ----------
    points_px : ndarray of float64, shape (n_points, 2)
        (row, column) of every point, chain after chain, in order along each chain.
    bounds : ndarray of int64, shape (n_chains + 1,)
        Chain c is ``points_px[bounds[c]:bounds[c + 1]]``.
    gradient : ndarray of float, shape (n_points, 2), optional
        (row, column) image gradient at every point.
    """

    points_px: np.ndarray
    bounds: np.ndarray
    gradient: np.ndarray | None = None

    @property
    def n_chains(self) -> int:
        return len(self.bounds) - 1


@dataclass(frozen=True)
class Segments:
    """Groups of chain points, each group one candidate straight line.

    Attributes
    ----------
    point_index : ndarray of int64, shape (n,)
        Rows of the chain point array, grouped by segment (segment s occupies
        ``point_index[bounds[s]:bounds[s + 1]]``).
    bounds : ndarray of int64, shape (n_segments + 1,)
    """

    point_index: np.ndarray
    bounds: np.ndarray

    @property
    def n_segments(self) -> int:
        return len(self.bounds) - 1

    def segment_id(self) -> np.ndarray:
        """Segment number of every entry of ``point_index``."""
        return np.repeat(np.arange(self.n_segments), np.diff(self.bounds))


def trace_edge_chains(edges: SubpixelEdges, *, min_points: int, step: int = 1) -> EdgeChains:
    """Link edge pixels into ordered chains of at least ``min_points`` pixels.

    ``cv2.findContours`` follows the border of every 8-connected edge component; on a
    one-pixel-wide curve the border walks along the curve and back.  Keeping only
    the first visit of each pixel (over all contours) turns each walk into runs of
    distinct, consecutive, 8-adjacent pixels: the chains.

    Parameters
    ----------
    edges : SubpixelEdges
    min_points : int
        Shortest chain kept, in pixels.
    step : int
        Every ``step``-th pixel of each chain is kept (starting with its first), and
        only those are refined to sub-pixel positions.
    """
    contours, _ = cv2.findContours(edges.edge_mask, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    long_contours = [c for c in contours if len(c) >= min_points]
    if not long_contours:
        return EdgeChains(np.empty((0, 2)), np.zeros(1, dtype=np.int64), np.empty((0, 2)))
    lengths = np.array([len(c) for c in long_contours])
    xy = np.concatenate(long_contours).reshape(-1, 2).astype(np.int64)
    contour_id = np.repeat(np.arange(len(long_contours)), lengths)
    n_cols = edges.edge_mask.shape[1]
    linear = xy[:, 1] * n_cols + xy[:, 0]
    # First visit of each pixel: its smallest position in the walk (an unbuffered
    # minimum per pixel is cheaper than sorting the walk); only the visited pixels
    # of the table are ever written or read.
    position = np.arange(len(linear))
    first = np.empty(edges.edge_mask.size, dtype=np.int64)
    first[linear] = len(linear)
    np.minimum.at(first, linear, position)
    keep = first[linear] == position
    # A run breaks where a pixel is a revisit or a new contour begins.
    new_run = np.ones(len(linear), dtype=bool)
    new_run[1:] = (~keep[:-1]) | (contour_id[1:] != contour_id[:-1])
    run_id = np.cumsum(new_run) - 1
    run_id = run_id[keep]
    kept_linear = linear[keep]
    run_start = np.flatnonzero(np.concatenate(([True], run_id[1:] != run_id[:-1])))
    run_length = np.diff(np.append(run_start, len(run_id)))
    long_run = run_length >= min_points
    starts = run_start[long_run]
    lengths = (run_length[long_run] + step - 1) // step
    take = ranges_to_index(np.zeros_like(starts), lengths) * step + np.repeat(starts, lengths)
    points, gradient = edges.at(kept_linear[take])
    bounds = np.concatenate(([0], np.cumsum(lengths))).astype(np.int64)
    return EdgeChains(points, bounds, gradient)


def cut_at_corners(
    points_px: np.ndarray, bounds: np.ndarray, *, tolerance_px: float, trim_points: int,
    min_points: int = 2,
) -> tuple[np.ndarray, np.ndarray]:
    """Cut chains at the vertices of their polygonal approximation.

    The approximation is Douglas-Peucker's (D. H. Douglas, T. K. Peucker, The
    Canadian Cartographer 10(2), 1973, doi:10.3138/FM57-6770-U75U-7727), the one
    ``cv2.approxPolyDP`` computes for an open curve: an interval whose farthest
    point lies more than ``tolerance_px`` from its chord is split there, until none
    is.  It is run on all chains at once, one recursion level per pass over the
    still-open intervals, so the cost is a few array passes per level instead of
    one OpenCV call (and its Python overhead) per chain.  An interval too short to
    give a piece of ``min_points`` is dropped unsplit: every piece it could be cut
    into would be shorter still.

    Parameters
    ----------
    points_px : ndarray, shape (n, 2)
        Chain points (in whatever geometry the straightness is judged: Devernay
        re-cuts in the undistorted geometry of the current estimate).
    bounds : ndarray, shape (n_chains + 1,)
    tolerance_px : float
        Douglas-Peucker tolerance (largest distance of a point from its chord).
    trim_points : int
        Points dropped at both ends of every piece: edges round off at corners.
    min_points : int
        Fewest points of a returned piece (at least 2).

    Returns
    -------
    starts, stops : ndarray of int64
        Index ranges ``[start, stop)`` of the pieces into ``points_px``.
    """
    bounds = np.asarray(bounds, dtype=np.int64)
    first, last = bounds[:-1], bounds[1:] - 1
    nonempty = last >= first
    first, last = first[nonempty], last[nonempty]
    if len(first) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    min_points = max(int(min_points), 2)
    # Row and column apart: gathers from contiguous 1-D arrays, and per-interval
    # values spread by np.repeat, are the cheap kinds of indexing.
    row = np.ascontiguousarray(points_px[:, 0])
    col = np.ascontiguousarray(points_px[:, 1])
    # Intervals [lo, hi] (inclusive vertex ends) still to be checked, and the
    # accepted ones: straight within the tolerance.
    lo, hi = first, last
    accepted_lo: list[np.ndarray] = []
    accepted_hi: list[np.ndarray] = []
    while True:
        long_enough = hi - lo - 2 * trim_points >= min_points
        lo, hi = lo[long_enough], hi[long_enough]
        if len(lo) == 0:
            break
        # Every interval left has interior points (hi - lo >= min_points >= 2).
        interior = ranges_to_index(lo + 1, hi)
        n_interior = hi - lo - 1
        anchor_row, anchor_col = row[lo], col[lo]
        chord_row, chord_col = row[hi] - anchor_row, col[hi] - anchor_col
        # |offset x chord| is the distance to the chord times its length: compare
        # it with tolerance x length (a chord of length 0 accepts, as OpenCV does).
        cross = np.abs(
            (row[interior] - np.repeat(anchor_row, n_interior)) * np.repeat(chord_col, n_interior)
            - (col[interior] - np.repeat(anchor_col, n_interior))
            * np.repeat(chord_row, n_interior))
        interval_start = np.concatenate(([0], np.cumsum(n_interior)[:-1]))
        farthest = np.maximum.reduceat(cross, interval_start)
        split = farthest > tolerance_px * np.hypot(chord_row, chord_col)
        accepted_lo.append(lo[~split])
        accepted_hi.append(hi[~split])
        if not split.any():
            break
        # First point reaching the maximum, as the recursive algorithm picks it.
        at_max = np.flatnonzero(np.repeat(split, n_interior)
                                & (cross == np.repeat(farthest, n_interior)))
        interval = np.searchsorted(interval_start, at_max, side="right") - 1
        first_hit = at_max[np.concatenate(([True], interval[1:] != interval[:-1]))]
        vertex = interior[first_hit]
        lo = np.concatenate([lo[split], vertex])
        hi = np.concatenate([vertex, hi[split]])
    if not accepted_lo:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    # Pieces in chain order, as the recursion would list them.
    start = np.concatenate(accepted_lo)
    order = np.argsort(start)
    start = start[order] + trim_points
    stop = np.concatenate(accepted_hi)[order] - trim_points
    return start.astype(np.int64), stop.astype(np.int64)


def join_collinear(
    points_px: np.ndarray,
    starts: np.ndarray,
    stops: np.ndarray,
    *,
    max_gap_px: float,
    max_angle_rad: float,
    tolerance_px: float,
) -> Segments:
    """Join pieces whose ends are close and aligned (Devernay's threshold T1).

    Two pieces are joined when an end of one lies within ``max_gap_px`` of an end
    of the other, their directions differ by less than ``max_angle_rad``, each end
    lies within ``tolerance_px`` of the other piece's line, and they do not
    overlap along the line.  A joined group is kept only if all its points lie
    within ``tolerance_px`` of the group's least-squares line; otherwise its
    pieces stay separate.
    """
    n_pieces = len(starts)
    if n_pieces == 0:
        return Segments(np.zeros(0, dtype=np.int64), np.zeros(1, dtype=np.int64))
    centroid, direction = _piece_lines(points_px, starts, stops)
    head = points_px[starts]
    tail = points_px[stops - 1]
    ends = np.concatenate([head, tail])
    pairs = cKDTree(ends).query_pairs(max_gap_px, output_type="ndarray")
    group = np.arange(n_pieces)
    if len(pairs):
        a = pairs[:, 0] % n_pieces
        b = pairs[:, 1] % n_pieces
        distinct = a != b
        a, b, ea, eb = a[distinct], b[distinct], pairs[distinct, 0], pairs[distinct, 1]
        cross = np.abs(direction[a, 0] * direction[b, 1] - direction[a, 1] * direction[b, 0])
        normal_a = np.column_stack([-direction[a, 1], direction[a, 0]])
        normal_b = np.column_stack([-direction[b, 1], direction[b, 0]])
        off_b = np.abs(np.sum((ends[eb] - centroid[a]) * normal_a, axis=1))
        off_a = np.abs(np.sum((ends[ea] - centroid[b]) * normal_b, axis=1))
        # No overlap: along a's direction, b's centroid lies beyond a's extent.
        along_b = np.sum((centroid[b] - centroid[a]) * direction[a], axis=1)
        half_a = 0.5 * np.abs(np.sum((tail[a] - head[a]) * direction[a], axis=1))
        ok = (
            (cross < np.sin(max_angle_rad))
            & (off_a < tolerance_px)
            & (off_b < tolerance_px)
            & (np.abs(along_b) > half_a)
        )
        if np.any(ok):
            group = component_labels(n_pieces, a[ok], b[ok])
    # Check each merged group's straightness (all groups at once); split back the
    # ones that bend.
    size = np.bincount(group, minlength=n_pieces)
    merged = size[group] > 1
    joined = merged.copy()
    if np.any(merged):
        members = np.flatnonzero(merged)
        index = ranges_to_index(starts[members], stops[members])
        label = np.repeat(group[members], stops[members] - starts[members])
        _, label = np.unique(label, return_inverse=True)
        n_merged = int(label.max()) + 1
        worst = worst_line_distance(points_px[index], label, n_merged)
        bent = np.zeros(n_pieces, dtype=bool)
        bent[members] = (worst > tolerance_px)[label[np.r_[0, np.cumsum(
            stops[members] - starts[members])[:-1]]]]
        joined &= ~bent
    # Order: single pieces by group, then the merged groups by group, each group's
    # pieces in index order; a segment begins at every piece but the later ones of
    # a group that stays joined.
    order = np.lexsort((np.arange(n_pieces), group, merged))
    ordered_group = group[order]
    begins = ~joined[order] | np.concatenate(([True], ordered_group[1:] != ordered_group[:-1]))
    lengths = stops[order] - starts[order]
    point_index = ranges_to_index(starts[order], stops[order])
    piece_start = np.concatenate(([0], np.cumsum(lengths)))
    bounds = np.append(piece_start[:-1][begins], piece_start[-1]).astype(np.int64)
    return Segments(point_index, bounds)


def segment_lengths(points_px: np.ndarray, segments: Segments) -> np.ndarray:
    """Extent of every segment's points along its least-squares line, in pixels."""
    if segments.n_segments == 0:
        return np.zeros(0)
    seg = segments.segment_id()
    pts = points_px[segments.point_index]
    centroid, direction = grouped_lines(pts, seg, segments.n_segments)
    along = np.sum((pts - centroid[seg]) * direction[seg], axis=1)
    starts = segments.bounds[:-1]
    return np.maximum.reduceat(along, starts) - np.minimum.reduceat(along, starts)


def select_segments(segments: Segments, keep: np.ndarray) -> Segments:
    """The segments flagged by the boolean array ``keep``."""
    starts = segments.bounds[:-1][keep]
    stops = segments.bounds[1:][keep]
    point_index = segments.point_index[ranges_to_index(starts, stops)]
    return Segments(point_index, np.concatenate(([0], np.cumsum(stops - starts))).astype(np.int64))


def _piece_lines(
    points_px: np.ndarray, starts: np.ndarray, stops: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    index = ranges_to_index(starts, stops)
    group = np.repeat(np.arange(len(starts)), stops - starts)
    return grouped_lines(points_px[index], group, len(starts))


def grouped_lines(
    points: np.ndarray, group: np.ndarray, n_groups: int
) -> tuple[np.ndarray, np.ndarray]:
    """Centroid and unit direction of the total-least-squares line of each group."""
    count = np.bincount(group, minlength=n_groups).astype(float)
    mean_r = np.bincount(group, points[:, 0], n_groups) / count
    mean_c = np.bincount(group, points[:, 1], n_groups) / count
    dr = points[:, 0] - mean_r[group]
    dc = points[:, 1] - mean_c[group]
    s_rr = np.bincount(group, dr * dr, n_groups)
    s_cc = np.bincount(group, dc * dc, n_groups)
    s_rc = np.bincount(group, dr * dc, n_groups)
    # Major axis of the scatter: angle of the principal eigenvector.
    angle = 0.5 * np.arctan2(2.0 * s_rc, s_rr - s_cc)
    direction = np.column_stack([np.cos(angle), np.sin(angle)])
    return np.column_stack([mean_r, mean_c]), direction


def worst_line_distance(points: np.ndarray, group: np.ndarray, n_groups: int) -> np.ndarray:
    """Largest distance of each group's points from the group's least-squares line."""
    centroid, direction = grouped_lines(points, group, n_groups)
    offset = points - centroid[group]
    distance = np.abs(offset[:, 1] * direction[group, 0] - offset[:, 0] * direction[group, 1])
    worst = np.zeros(n_groups)
    np.maximum.at(worst, group, distance)
    return worst


def component_labels(n_nodes: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Connected components of the undirected graph with edges (a[i], b[i]).

    Labels 0 .. n_components - 1, numbered in the order of each component's
    smallest node: the labels ``scipy.sparse.csgraph.connected_components`` gives
    (it searches from nodes 0, 1, ... in turn).  Here every node takes the smallest
    node it reaches by minimum-label propagation with pointer jumping (a few passes
    over the edges), without building a sparse matrix for the few hundred edges of
    one photo.
    """
    label = np.arange(n_nodes)
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    while True:
        smaller = np.minimum(label[a], label[b])
        new = label.copy()
        np.minimum.at(new, a, smaller)
        np.minimum.at(new, b, smaller)
        # Pointer jumping: a label is a node whose own label may be smaller still.
        while True:
            jumped = new[new]
            if np.array_equal(jumped, new):
                break
            new = jumped
        if np.array_equal(new, label):
            break
        label = new
    return np.unique(label, return_inverse=True)[1].reshape(-1)


def ranges_to_index(starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """Concatenation of ``arange(start, stop)`` for every pair, vectorised."""
    lengths = stops - starts
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offsets = np.repeat(starts - np.concatenate(([0], np.cumsum(lengths)[:-1])), lengths)
    return np.arange(total, dtype=np.int64) + offsets
