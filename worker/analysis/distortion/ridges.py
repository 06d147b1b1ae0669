"""Thin lines (ridges 1-4 px wide) as one sub-pixel centre line each.

Cornices, mortar joints, window mullions, cables and printed rules are dark or
bright bars a few pixels wide.  On the reduced image where edges are detected
(:mod:`~lensprint.worker.analysis.distortion.chains`) such a bar is narrower than
a pixel: its two borders are weak and close, often below the Canny thresholds, and
where Canny does find them they are two edges of one scene line.  Here a bar is
found as one curvilinear structure, following C. Steger, "An unbiased detector of
curvilinear structures", IEEE PAMI 20(2):113-125, 1998, doi:10.1109/34.659930:

* the Hessian of the Gaussian-smoothed image gives, per pixel, the direction n
  across the bar (eigenvector of the eigenvalue of largest magnitude, lambda) and
  the second-order Taylor model of the profile along n;
* a pixel is a centre-line pixel when the profile's extremum, at
  ``t = -(g . n) / lambda`` along n (g the gradient), falls inside the pixel, and
  ``|lambda|`` passes a hysteresis pair of thresholds (Steger's section 3.1);
* dark bars have lambda > 0, bright ones lambda < 0.

A bar gives one centre line; where Canny also finds its two borders, the
uncertainty counts the three parallel lines as one cluster
(:func:`~lensprint.worker.analysis.distortion.grouping.pair_parallel_twins`), never
as independent lines.  A sharpening halo beside a step edge is a thin band too, but
one-sided: only profiles that come back on both sides are bars.  Chains found on a
reduced image are brought to full-resolution accuracy by
:func:`refine_ridge_centre`: the extremum of the smoothed full-resolution profile
across the bar.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from lensprint.worker.analysis.distortion.edges import sample_profiles

# A centre line, not a blob or a corner: the other eigenvalue at most this fraction
# of lambda (a straight bar has none across its length).
_MAX_EIGEN_RATIO = 0.5
# A bar's profile, this far either side of its centre (detection pixels, about two
# smoothing sigmas), has come back by at least this share of the larger of its two
# contrasts.
_BAR_HALF_WIDTH_PX = 2
_MIN_BAR_SYMMETRY = 0.5


@dataclass(frozen=True)
class SubpixelRidges:
    """Centre-line pixels of thin bars, with their sub-pixel positions.

    Attributes
    ----------
    edge_mask : ndarray of uint8, shape (n_rows, n_cols)
        255 on centre-line pixels (the name lets
        :func:`~lensprint.worker.analysis.distortion.segments.trace_edge_chains` trace
        them as it traces edges), one-pixel border cleared.
    offset_row, offset_col : ndarray of float32
        Sub-pixel offset of the centre from each pixel.
    normal_row, normal_col : ndarray of float32
        Direction across the bar (row component >= 0), times lambda: its sign
        tells dark (> 0) from bright (< 0) bars.
    """

    edge_mask: np.ndarray
    offset_row: np.ndarray
    offset_col: np.ndarray
    normal_row: np.ndarray
    normal_col: np.ndarray

    def at(self, linear_index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sub-pixel (row, column) and signed normal (row, column) of centre pixels."""
        n_cols = self.edge_mask.shape[1]
        rows, cols = np.divmod(linear_index, n_cols)
        points = np.column_stack([rows + self.offset_row.ravel()[linear_index],
                                  cols + self.offset_col.ravel()[linear_index]])
        normal = np.column_stack([self.normal_row.ravel()[linear_index],
                                  self.normal_col.ravel()[linear_index]])
        return points, normal.astype(np.float64)


def detect_ridges(
    gray: np.ndarray, *, smoothing_sigma_px: float, low_threshold: float,
    high_threshold: float,
) -> SubpixelRidges:
    """Centre lines of dark and bright bars of ``gray`` (Steger 1998).

    Parameters
    ----------
    gray : ndarray, shape (n_rows, n_cols)
        Luminance on the 0-255 scale.
    smoothing_sigma_px : float
        Gaussian scale of the derivatives: bars up to about ``2 sqrt(3)`` sigma
        wide answer (wider ones have a flat top, no second derivative).
    low_threshold, high_threshold : float
        Hysteresis on ``|lambda|`` (grey levels per pixel squared): centre pixels
        above ``low_threshold`` are kept where their 8-connected component reaches
        ``high_threshold``.

    Returns
    -------
    SubpixelRidges
    """
    smooth = cv2.GaussianBlur(gray.astype(np.float32, copy=False), (0, 0),
                              smoothing_sigma_px, borderType=cv2.BORDER_REPLICATE)
    # Sobel 3x3 kernels: first derivative x 8, second derivative x 4.
    g_row = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    g_col = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    h_rr = cv2.Sobel(smooth, cv2.CV_32F, 0, 2, ksize=3, scale=0.25)
    h_cc = cv2.Sobel(smooth, cv2.CV_32F, 2, 0, ksize=3, scale=0.25)
    h_rc = cv2.Sobel(smooth, cv2.CV_32F, 1, 1, ksize=3, scale=0.25)
    half_trace = 0.5 * (h_rr + h_cc)
    root = cv2.magnitude(0.5 * (h_rr - h_cc), h_rc)
    # |lambda| = |half_trace| + root: only pixels above the low threshold need the
    # rest (direction, offset), a small share of the image.
    strength = np.abs(half_trace) + root
    strength[0, :] = strength[-1, :] = 0
    strength[:, 0] = strength[:, -1] = 0
    index = np.flatnonzero(strength >= low_threshold)
    lam = np.where(half_trace.ravel()[index] >= 0, 1.0, -1.0) * strength.ravel()[index]
    other = 2.0 * half_trace.ravel()[index] - lam
    n_row, n_col = _eigenvector(h_rr.ravel()[index], h_cc.ravel()[index],
                                h_rc.ravel()[index], lam)
    t = -(g_row.ravel()[index] * n_row + g_col.ravel()[index] * n_col) / lam
    offset_row, offset_col = t * n_row, t * n_col
    centre = ((np.abs(offset_row) <= 0.5) & (np.abs(offset_col) <= 0.5)
              & (np.abs(other) <= _MAX_EIGEN_RATIO * np.abs(lam)))
    centre[centre] = _is_bar(smooth, index[centre], n_row[centre], n_col[centre],
                             lam[centre])
    index, lam = index[centre], lam[centre]
    candidate = np.zeros(gray.shape, dtype=bool)
    candidate.ravel()[index] = True
    mask = _hysteresis(candidate, strength >= high_threshold)
    kept = mask.ravel()[index] > 0
    index = index[kept]
    fields = [np.zeros(gray.shape, np.float32) for _ in range(4)]
    for field, values in zip(fields, (offset_row[centre][kept], offset_col[centre][kept],
                                      n_row[centre][kept] * lam[kept],
                                      n_col[centre][kept] * lam[kept]), strict=True):
        field.ravel()[index] = values
    return SubpixelRidges(mask, *fields)


def _is_bar(smooth: np.ndarray, index: np.ndarray, n_row: np.ndarray, n_col: np.ndarray,
            lam: np.ndarray) -> np.ndarray:
    """Whether the profile across each candidate returns on both sides: a bar.

    A sharpening halo beside a step edge (the overshoot cameras add) is a thin
    bright or dark band too, but on one side the profile goes on to the step's
    other level.  Taking it would trade the well-located edge for its halo.
    """
    rows, cols = np.divmod(index, smooth.shape[1])
    unit = np.column_stack([n_row, n_col])
    _, profile = sample_profiles(smooth, np.column_stack([rows, cols]).astype(np.float64),
                                 unit, _BAR_HALF_WIDTH_PX)
    # The bar as a maximum: dark bars (lambda > 0) turned over.
    profile = profile * -np.sign(lam)[:, None]
    centre = profile[:, _BAR_HALF_WIDTH_PX]
    left, right = centre - profile[:, 0], centre - profile[:, -1]
    low, high = np.minimum(left, right), np.maximum(left, right)
    return (low > 0) & (low >= _MIN_BAR_SYMMETRY * high)


def _eigenvector(h_rr: np.ndarray, h_cc: np.ndarray, h_rc: np.ndarray,
                 lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit eigenvector (row, column) of [[h_rr, h_rc], [h_rc, h_cc]] for ``lam``,
    oriented with its row component >= 0 (so that the sign of ``n * lam`` tells
    dark from bright)."""
    # (lam - h_cc, h_rc) and (h_rc, lam - h_rr) are both eigenvectors; take the
    # longer, the other vanishes for axis-aligned bars.
    a_row, a_col = lam - h_cc, h_rc
    b_row, b_col = h_rc, lam - h_rr
    use_a = np.hypot(a_row, a_col) >= np.hypot(b_row, b_col)
    v_row, v_col = np.where(use_a, a_row, b_row), np.where(use_a, a_col, b_col)
    length = np.maximum(np.hypot(v_row, v_col), 1e-12)
    v_row, v_col = v_row / length, v_col / length
    flip = (v_row < 0) | ((v_row == 0) & (v_col < 0))
    return np.where(flip, -v_row, v_row), np.where(flip, -v_col, v_col)


def refine_ridge_centre(
    smooth: np.ndarray, points_px: np.ndarray, signed_normal: np.ndarray, *,
    half_width_px: int,
) -> np.ndarray:
    """Move centre points across their bar to the extremum of ``smooth``.

    The smoothed full-resolution profile is sampled at unit steps along the
    normal, turned so the bar is a maximum (dark bars, lambda > 0, are minima), and
    the largest interior sample is refined by a parabola through it and its two
    neighbours.

    Parameters
    ----------
    smooth : ndarray of float32
        The Gaussian-smoothed full-resolution image.
    points_px : ndarray, shape (n, 2)
        Approximate (row, column) of each centre point, full-resolution pixels.
    signed_normal : ndarray, shape (n, 2)
        Direction across the bar (row component >= 0) times lambda, as
        :meth:`SubpixelRidges.at` gives it (positive multiples of it are fine).
    half_width_px : int
        Profile samples from -half_width_px to +half_width_px.

    Returns
    -------
    ndarray, shape (n, 2)
        Refined (row, column); points whose profile has its extremum at an end of
        the window keep their position.
    """
    if len(points_px) == 0:
        return np.asarray(points_px, dtype=float).reshape(0, 2)
    length = np.maximum(np.hypot(signed_normal[:, 0], signed_normal[:, 1]), 1e-12)
    unit = signed_normal / length[:, None]
    # The sign of lambda: that of the row component (or of the column component
    # where the normal is horizontal).  Dark bars (lambda > 0) are profile minima:
    # their negative is a maximum.
    lam_sign = np.where(signed_normal[:, 0] != 0, np.sign(signed_normal[:, 0]),
                        np.sign(signed_normal[:, 1]))
    sign = -lam_sign
    offsets, profile = sample_profiles(smooth, points_px, unit, half_width_px)
    profile = profile * sign[:, None]
    inner = profile[:, 1:-1]
    peak = np.argmax(inner, axis=1) + 1
    index = np.arange(len(points_px))
    left, centre, right = profile[index, peak - 1], profile[index, peak], profile[index, peak + 1]
    curvature = left - 2.0 * centre + right
    interior = (centre >= left) & (centre >= right) & (curvature < 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(interior, 0.5 * (left - right) / curvature, 0.0)
    shift = np.where(interior, offsets[peak] + np.clip(vertex, -0.5, 0.5), 0.0)
    return points_px + unit * shift[:, None]


def _hysteresis(candidate: np.ndarray, strong: np.ndarray) -> np.ndarray:
    """255 on the 8-connected components of ``candidate`` holding a strong pixel."""
    n, labels = cv2.connectedComponents(candidate.astype(np.uint8), connectivity=8)
    keep = np.zeros(n, dtype=bool)
    keep[np.unique(labels[candidate & strong])] = True
    keep[0] = False
    return np.where(keep[labels], np.uint8(255), np.uint8(0))
