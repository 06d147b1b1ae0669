"""Sub-pixel edge points: Canny edges refined across the edge by a parabola.

Whole-pixel Canny output quantises every edge to the pixel grid, an error of up to
half a pixel that is as large as the lens distortion signal near the image centre.
Devernay's refinement (F. Devernay, "A non-maxima suppression method for edge
detection with sub-pixel accuracy", INRIA RR-2724, 1995; used by Devernay &
Faugeras, "Straight lines have to be straight", Machine Vision and Applications 13,
2001, doi:10.1007/PL00013269) fits a parabola to the gradient magnitude at the edge
pixel and its two neighbours along the (quantised) gradient direction and moves the
point to the parabola's vertex.  For a straight edge every direction that crosses it
sees the same profile, so the vertex lies on the edge whichever of the four
quantised directions is used.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from lensprint.worker.analysis.errors import AnalysisError

# tan(22.5 deg): boundary between an axis-aligned and a diagonal gradient direction.
_TAN_22_5 = 0.41421356
_REMAP_ROWS = 32_000
_REMAP_COLS = 1024


@dataclass(frozen=True)
class SubpixelEdges:
    """Edge pixels of one image, refined to sub-pixel positions on request.

    Only the pixels of long chains are ever used, a fraction of all edge pixels, so
    the parabola refinement is computed for the pixels asked for (:meth:`at`), not
    for the whole edge map.

    Attributes
    ----------
    edge_mask : ndarray of uint8, shape (n_rows, n_cols)
        Canny output (255 on edge pixels), with a one-pixel border cleared.
    d_row, d_col : ndarray of float32, shape (n_rows, n_cols)
        Sobel gradient of the smoothed image.
    """

    edge_mask: np.ndarray
    d_row: np.ndarray
    d_col: np.ndarray

    def at(self, linear_index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sub-pixel (row, column) and (row, column) gradient of edge pixels.

        Parameters
        ----------
        linear_index : ndarray of int
            Row-major indices of edge pixels (not on the image border).

        Returns
        -------
        points_px, gradient : ndarray of float64, shape (n, 2)
        """
        n_cols = self.edge_mask.shape[1]
        flat_col = self.d_col.ravel()
        flat_row = self.d_row.ravel()
        g_col = flat_col[linear_index]
        g_row = flat_row[linear_index]
        abs_col = np.abs(g_col)
        abs_row = np.abs(g_row)
        # Quantised gradient direction as a (row, col) step of -1, 0 or +1.
        step_row = np.where(abs_row > _TAN_22_5 * abs_col, np.sign(g_row), 0.0)
        step_col = np.where(abs_col > _TAN_22_5 * abs_row, np.sign(g_col), 0.0)
        offset = (step_row * n_cols + step_col).astype(np.int64)
        before = linear_index - offset
        after = linear_index + offset
        m_minus = np.hypot(flat_col[before], flat_row[before])
        m_centre = np.hypot(g_col, g_row)
        m_plus = np.hypot(flat_col[after], flat_row[after])
        curvature = m_minus - 2.0 * m_centre + m_plus
        with np.errstate(divide="ignore", invalid="ignore"):
            vertex = np.where(curvature < 0, 0.5 * (m_minus - m_plus) / curvature, 0.0)
        vertex = np.clip(vertex, -0.5, 0.5)
        rows, cols = np.divmod(linear_index, n_cols)
        points = np.column_stack([rows + vertex * step_row, cols + vertex * step_col])
        return points, np.column_stack([g_row, g_col]).astype(np.float64)


def detect_subpixel_edges(
    gray: np.ndarray,
    *,
    smoothing_sigma_px: float = 1.0,
    low_threshold: float = 20.0,
    high_threshold: float = 50.0,
) -> SubpixelEdges:
    """Detect Canny edges, to be refined across the edge to sub-pixel accuracy.

    Parameters
    ----------
    gray : ndarray, shape (n_rows, n_cols)
        Luminance on the 0-255 scale (any real dtype).
    smoothing_sigma_px : float
        Standard deviation of the Gaussian applied before differentiation.
    low_threshold, high_threshold : float
        Canny hysteresis thresholds on the 3x3 Sobel gradient magnitude of the
        smoothed image (a step of contrast C gives a magnitude of about 4 C before
        smoothing).

    Returns
    -------
    SubpixelEdges

    Notes
    -----
    The parabola through the gradient magnitudes m-, m0, m+ at offsets -1, 0, +1
    (in steps of the quantised direction) has its vertex at
    ``0.5 (m- - m+) / (m- - 2 m0 + m+)`` steps; it is clipped to half a step
    because non-maximum suppression guarantees m0 is the largest of the three.
    """
    if gray.ndim != 2:
        raise AnalysisError(f"gray must be 2-D, got shape {gray.shape}", code="bad_input")
    if smoothing_sigma_px <= 0:
        raise AnalysisError("smoothing_sigma_px must be > 0", code="bad_input")
    if not 0 < low_threshold <= high_threshold:
        raise AnalysisError(
            "need 0 < low_threshold <= high_threshold", code="bad_input"
        )
    smooth = cv2.GaussianBlur(
        gray.astype(np.float32, copy=False), (0, 0), smoothing_sigma_px,
        borderType=cv2.BORDER_REPLICATE,
    )
    d_col = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3)
    d_row = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3)
    # Canny takes int16 derivatives (cv2.add rounds as np.rint, in one pass); the
    # float ones are kept for the refinement.
    edge_mask = cv2.Canny(
        cv2.add(d_col, 0.0, dtype=cv2.CV_16S), cv2.add(d_row, 0.0, dtype=cv2.CV_16S),
        low_threshold, high_threshold, L2gradient=True,
    )
    edge_mask[0, :] = edge_mask[-1, :] = 0
    edge_mask[:, 0] = edge_mask[:, -1] = 0
    return SubpixelEdges(edge_mask=edge_mask, d_row=d_row, d_col=d_col)


def refine_along_gradient(
    smooth: np.ndarray, points_px: np.ndarray, gradient: np.ndarray, *,
    half_width_px: int = 3,
) -> np.ndarray:
    """Move edge points along their gradient to the derivative peak of ``smooth``.

    Used to bring points found on a downsampled image back to full-resolution
    accuracy: the profile of the smoothed full-resolution image is sampled
    (bilinearly) at unit steps along the gradient direction, differentiated by
    differences, and the peak of the derivative is located by a parabola through
    the logarithms of the three samples around the largest one (exact for a
    Gaussian-blurred step; R. B. Fisher, D. K. Naidu, "A comparison of algorithms
    for subpixel peak detection", 1996).  Only the across-edge position changes,
    which is what a line fit measures.

    Parameters
    ----------
    smooth : ndarray of float32, shape (n_rows, n_cols)
        The Gaussian-smoothed full-resolution image.
    points_px : ndarray, shape (n, 2)
        Approximate (row, column) of each edge point, full-resolution pixels.
    gradient : ndarray, shape (n, 2)
        (row, column) gradient direction at each point (any length, not zero).
    half_width_px : int
        Profile samples from -half_width_px to +half_width_px.

    Returns
    -------
    ndarray, shape (n, 2)
        Refined (row, column); points whose profile has no interior peak keep
        their position.
    """
    if len(points_px) == 0:
        return np.asarray(points_px, dtype=float).reshape(0, 2)
    unit = gradient / np.maximum(np.hypot(gradient[:, 0], gradient[:, 1]), 1e-12)[:, None]
    offsets, profile = sample_profiles(smooth, points_px, unit, half_width_px)
    # Derivative at the half-integer offsets -h + 0.5 ... h - 0.5.
    derivative = np.diff(profile, axis=1)
    inner = derivative[:, 1:-1]
    peak = np.argmax(inner, axis=1) + 1
    index = np.arange(len(points_px))
    left, centre, right = (derivative[index, peak - 1], derivative[index, peak],
                           derivative[index, peak + 1])
    positive = (left > 0) & (centre > 0) & (right > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        l_log, c_log, r_log = (np.log(np.where(positive, v, 1.0)) for v in (left, centre, right))
        curvature = l_log - 2.0 * c_log + r_log
        vertex = np.where(positive & (curvature < 0), 0.5 * (l_log - r_log) / curvature, 0.0)
    vertex = np.clip(vertex, -0.5, 0.5)
    shift = offsets[peak] + 0.5 + vertex
    shift = np.where(centre > 0, shift, 0.0)
    return points_px + unit * shift[:, None]


def sample_profiles(
    smooth: np.ndarray, points_px: np.ndarray, unit: np.ndarray, half_width_px: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear samples of ``smooth`` at unit steps along ``unit`` through each point.

    Returns
    -------
    offsets : ndarray, shape (2 half_width_px + 1,)
        The steps, -half_width_px ... +half_width_px.
    profile : ndarray of float64, shape (n, 2 half_width_px + 1)
    """
    offsets = np.arange(-half_width_px, half_width_px + 1, dtype=np.float64)
    shape = (len(points_px), len(offsets))
    # All samples in one map of _REMAP_COLS columns: cv2.remap's cost is mostly per
    # map row (a third less than one row of 2 h + 1 samples per point), and each
    # sample is computed alone, so the values are the same.
    n_samples = shape[0] * shape[1]
    n_map_rows = -(-n_samples // _REMAP_COLS)
    maps = np.zeros((2, n_map_rows * _REMAP_COLS), np.float32)
    maps[0, :n_samples] = (points_px[:, 1:] + unit[:, 1:] * offsets).ravel()
    maps[1, :n_samples] = (points_px[:, :1] + unit[:, :1] * offsets).ravel()
    maps = maps.reshape(2, n_map_rows, _REMAP_COLS)
    # cv2.remap takes maps of fewer than 2^15 rows: long point lists go in blocks.
    profile = np.concatenate([
        cv2.remap(smooth, maps[0, i:i + _REMAP_ROWS], maps[1, i:i + _REMAP_ROWS],
                  cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).ravel()
        for i in range(0, n_map_rows, _REMAP_ROWS)])[:n_samples]
    return offsets, profile.reshape(shape).astype(np.float64)
