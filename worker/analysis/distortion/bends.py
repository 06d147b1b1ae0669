"""Lines the radial model cannot straighten: a bow that disagrees with the others.

After the joint fit every segment is undistorted with the fitted k.  A straight
scene line then has no systematic bend left, whatever its position: the radial
model has taken out what all lines share.  A sagging cornice, an arch, a kerb
that curves or foliage keeps a bow of its own.  The total RMS about the line
(``selection.fit_without_outliers``) hardly sees a bow of half a pixel on a line
whose points scatter by a third of a pixel, but a quadratic fitted along the line
integrates it over all the line's points.

Per segment, a parabola across the line, ``across = b0 + b1 t + b2 t^2`` with
``t`` the position along the line scaled to [-1, 1], gives the bow (the middle's
offset from the chord through the ends, ``-b2``, in pixels, signed towards the
image centre so that lines on opposite sides of the frame compare) and its
standard error from the residual scatter about the parabola.  Lines are judged
against each other, as in Devernay & Faugeras (2001, section 4.3), who drop the
segments whose distortion error stays large after the fit: the bow of each segment
minus the median bow, over the robust spread of the bows across segments (MAD,
which takes in the smooth wander of real edges that the white-noise standard
error does not) combined with its own standard error.  A segment beyond
``bow_sigmas`` of that combined scale is bent in the scene; a robust outlier rule
in the sense of P. J. Rousseeuw & C. Croux, "Alternatives to the median absolute
deviation", JASA 88(424):1273-1283, 1993 (the MAD's 1.4826 consistency factor).
"""

from __future__ import annotations

import numpy as np

from lensprint.worker.analysis.distortion.radial_fit import undistort

#: Fewer segments than this: the spread of bows across segments is not estimated
#: well enough to call any of them an outlier (none is).
MIN_SEGMENTS_JUDGED = 8


def segment_bows(points: np.ndarray, segment_id: np.ndarray, n_segments: int,
                 k: np.ndarray, pixels_per_unit: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Bow of every segment under ``k`` and its standard error, in pixels.

    Parameters
    ----------
    points : ndarray, shape (n_points, 2)
        Distorted points, normalised (centred, half-diagonal units).
    segment_id : ndarray of int, shape (n_points,)
        Non-decreasing segment index of each point.
    n_segments : int
    k : ndarray, shape (2,)
        The fitted k1, k2.
    pixels_per_unit : float
        The half-diagonal in pixels.

    Returns
    -------
    bow_px, bow_se_px : ndarray, shape (n_segments,)
        Positive: the middle of the segment lies towards the image centre from its
        chord.  Segments with fewer than four points get bow 0 and an infinite
        standard error.
    """
    u = undistort(np.asarray(points, dtype=float), np.asarray(k, dtype=float))
    count = np.bincount(segment_id, minlength=n_segments).astype(float)
    safe = np.maximum(count, 1.0)
    centroid = np.stack([np.bincount(segment_id, u[:, j], n_segments) for j in (0, 1)],
                        axis=1) / safe[:, None]
    d = u - centroid[segment_id]
    sxx = np.bincount(segment_id, d[:, 0] * d[:, 0], n_segments)
    syy = np.bincount(segment_id, d[:, 1] * d[:, 1], n_segments)
    sxy = np.bincount(segment_id, d[:, 0] * d[:, 1], n_segments)
    angle = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    direction = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    normal = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
    along = np.einsum("ij,ij->i", d, direction[segment_id])
    across = np.einsum("ij,ij->i", d, normal[segment_id]) * pixels_per_unit
    half_length = np.zeros(n_segments)
    np.maximum.at(half_length, segment_id, np.abs(along))
    t = along / np.maximum(half_length, 1e-12)[segment_id]
    # Unweighted normal equations of the parabola, per segment.
    powers = np.stack([t**j for j in range(5)], axis=1)
    moments = np.stack([np.bincount(segment_id, powers[:, j], n_segments)
                        for j in range(5)], axis=1)
    normal_matrix = moments[:, [[0, 1, 2], [1, 2, 3], [2, 3, 4]]]
    rhs = np.stack([np.bincount(segment_id, across * powers[:, j], n_segments)
                    for j in range(3)], axis=1)
    usable = count >= 4
    bow = np.zeros(n_segments)
    se = np.full(n_segments, np.inf)
    if usable.any():
        matrix = normal_matrix[usable] + 1e-12 * np.eye(3)
        inverse = np.linalg.inv(matrix)
        beta = np.einsum("sij,sj->si", inverse, rhs[usable])
        coefficients = np.zeros((n_segments, 3))
        coefficients[usable] = beta
        fitted = np.einsum("ij,ij->i", powers[:, :3], coefficients[segment_id])
        rss = np.bincount(segment_id, (across - fitted) ** 2, n_segments)[usable]
        variance = rss / np.maximum(count[usable] - 3.0, 1.0)
        # Towards the centre: the normal's sign against the centroid's direction.
        towards = -np.sign(np.einsum("ij,ij->i", normal[usable], centroid[usable]))
        towards[towards == 0] = 1.0
        bow[usable] = -beta[:, 2] * towards
        se[usable] = np.sqrt(variance * inverse[:, 2, 2])
    return bow, se


def bent_segments(bow_px: np.ndarray, bow_se_px: np.ndarray, bow_sigmas: float
                  ) -> np.ndarray:
    """Boolean mask of segments whose bow disagrees with the other segments'.

    The deviation from the median bow over ``sqrt(tau^2 + se^2)``, tau the MAD
    spread of the bows (1.4826 x median absolute deviation), beyond
    ``bow_sigmas``.  With fewer than :data:`MIN_SEGMENTS_JUDGED` usable segments
    none is flagged.
    """
    usable = np.isfinite(bow_se_px)
    bent = np.zeros(len(bow_px), dtype=bool)
    if usable.sum() < MIN_SEGMENTS_JUDGED:
        return bent
    centre = float(np.median(bow_px[usable]))
    deviation = bow_px - centre
    tau = 1.4826 * float(np.median(np.abs(deviation[usable])))
    scale = np.sqrt(tau * tau + bow_se_px[usable] ** 2)
    bent[usable] = np.abs(deviation[usable]) > bow_sigmas * np.maximum(scale, 1e-12)
    return bent
