"""Fit of the radial distortion k1, k2 that makes given point groups straight.

Model (SPEC section 1): r_u = r_d + k1 r_d^3 + k2 r_d^5 about the image centre, radii
in units of half the image diagonal, i.e. p_u = p_d (1 + k1 r_d^2 + k2 r_d^4).

Cost (Devernay & Faugeras, "Straight lines have to be straight", Machine Vision and
Applications 13, 2001, doi:10.1007/PL00013269, section 4): the sum over segments of
the (robustly weighted) squared distances of the undistorted points to the segment's
total-least-squares line; with ``geometric=True`` (the estimator's default) each
squared distance is divided by the undistortion's stretch across the line, making it
a distance in the photo (:class:`_Geometric`).  The lines are eliminated by variable
projection and the Jacobian uses Kaufman's approximation, dropping the derivative of
the line direction, which vanishes to first order at the optimum (G. H. Golub,
V. Pereyra, "Separable nonlinear least squares", Inverse Problems 19, 2003,
doi:10.1088/0266-5611/19/2/201).

Speed: p_u is linear in k, p_u = p + k1 p r^2 + k2 p r^4, so with the stacked point
z = (p, p r^2, p r^4) in R^6 every quantity a Gauss-Newton step needs (each
segment's line, the residual sum, J^T W r, J^T W J) is a quadratic form of the
segment's weighted 6x6 scatter of z.  The point data are reduced to those scatters
once per weight update; a step then costs O(segments), not O(points).  The robust
(soft-L1) loss is minimised by iteratively reweighted least squares, jointly over
k and the lines: the fixed point is the stationary point of
sum_i rho(r_i^2) over k1, k2 and every line (P. J. Huber, "Robust Statistics",
Wiley 1981, section 7.8).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Upper-triangle (row, column) index pairs of a 6x6 symmetric matrix.
_PAIR_ROW, _PAIR_COL = np.triu_indices(6)


@dataclass(frozen=True)
class RadialFit:
    """Result of one fit.

    Attributes
    ----------
    k : ndarray, shape (2,)
        (k1, k2).
    covariance : ndarray, shape (2, 2)
        Cluster-robust (segments as clusters) covariance of k.
    residual_px : ndarray, shape (n_points,)
        Signed distance of each undistorted point to its segment's line, pixels.
    segment_rms_px : ndarray, shape (n_segments,)
        Root-mean-square of ``residual_px`` over each segment.
    success : bool
        Whether the iteration converged.
    weight : ndarray, shape (n_points,), optional
        The robust weight of every point at the end.
    """

    k: np.ndarray
    covariance: np.ndarray
    residual_px: np.ndarray
    segment_rms_px: np.ndarray
    success: bool
    weight: np.ndarray | None = None


def undistort(points: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Map distorted to undistorted centred, normalised points (one row per point)."""
    r2 = np.einsum("ij,ij->i", points, points)
    return points * (1.0 + k[0] * r2 + k[1] * r2 * r2)[:, None]


def fit_radial_distortion(
    points: np.ndarray,
    segment_id: np.ndarray,
    n_segments: int,
    *,
    k_start: np.ndarray,
    pixels_per_unit: float,
    robust_scale_px: float,
    max_iterations: int = 100,
    tolerance: float = 1e-7,
    weight_updates: int | None = None,
) -> RadialFit:
    """Robust least-squares k1, k2 straightening every segment.

    Parameters
    ----------
    points : ndarray, shape (n, 2)
        Distorted points, centred on the image centre and divided by the half
        diagonal.
    segment_id : ndarray of int, shape (n,)
        Segment of every point, values in ``range(n_segments)``, non-decreasing
        (the points of a segment are contiguous).
    n_segments : int
    k_start : ndarray, shape (2,)
        Starting (k1, k2).
    pixels_per_unit : float
        Half the image diagonal in pixels: residuals are expressed in pixels so that
        ``robust_scale_px`` is a pixel distance.
    robust_scale_px : float
        Soft-L1 loss scale: residuals beyond it count linearly, not quadratically.
    max_iterations : int
        Reweighted Gauss-Newton steps at most.
    tolerance : float
        Convergence: largest change of k1 or k2 in a step.
    weight_updates : int, optional
        Reweight only this many times, then keep the weights and run Gauss-Newton
        to convergence (used for the small perturbation refits of the centre
        uncertainty); default: reweight at every step.

    Returns
    -------
    RadialFit

    Notes
    -----
    The covariance is the sandwich estimator with segments as clusters
    (K.-Y. Liang, S. L. Zeger, Biometrika 73, 1986, doi:10.1093/biomet/73.1.13):
    edge points along one segment share blur, JPEG block and texture errors, so
    treating them as independent would claim a precision the image does not have.
    """
    problem = RadialProblem(points, segment_id, n_segments)
    return problem.solve(k_start, pixels_per_unit=pixels_per_unit,
                         robust_scale_px=robust_scale_px, max_iterations=max_iterations,
                         tolerance=tolerance, weight_updates=weight_updates)


class RadialProblem:
    """The point data of one fit, reduced once, solvable repeatedly.

    Holds the stacked points z = (p, p r^2, p r^4), centred per segment, and their
    products; :meth:`select` drops segments without recomputing them (the outlier
    loop refits after dropping curved segments).

    Parameters
    ----------
    points, segment_id, n_segments
        As for :func:`fit_radial_distortion`.
    """

    def __init__(self, points: np.ndarray, segment_id: np.ndarray, n_segments: int):
        points = np.asarray(points, dtype=float)
        segment_id = np.asarray(segment_id)
        if len(segment_id) > 1 and np.any(np.diff(segment_id) < 0):
            raise ValueError("segment_id must be non-decreasing")
        r2 = np.einsum("ij,ij->i", points, points)
        z = np.concatenate([points, points * r2[:, None], points * (r2 * r2)[:, None]],
                           axis=1)
        count = np.bincount(segment_id, minlength=n_segments)
        self._set(segment_id, n_segments, count)
        # Centring each segment first keeps the scatters free of cancellation.
        mean = self._sums(np.ones(len(z)), z) / np.maximum(self.count, 1.0)[:, None]
        self.z = z - mean[segment_id]
        self._moments = np.concatenate(
            [np.ones((len(z), 1)), self.z, self.z[:, _PAIR_ROW] * self.z[:, _PAIR_COL]],
            axis=1)
        # The noise moments serve only a noise-corrected fit (``noise_var`` > 0, off by
        # default): built on first use, they cost as much as all the others.
        self._points = points
        self._noise: np.ndarray | None = None
        self._unweighted: np.ndarray | None = None
        self._xy_r2: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def _set(self, segment_id: np.ndarray, n_segments: int, count: np.ndarray) -> None:
        self.segment_id = segment_id
        self.n_segments = n_segments
        self.count = count.astype(float)
        self._counts = count.astype(np.int64)
        # Where each segment's points start, for the segments that have any
        # (subsampling can leave a short one empty).
        self._nonempty = count > 0
        self._starts = np.concatenate(([0], np.cumsum(count)[:-1])).astype(np.int64)[self._nonempty]

    def select(self, keep: np.ndarray) -> RadialProblem:
        """The same problem restricted to the segments flagged by boolean ``keep``."""
        keep = np.asarray(keep, dtype=bool)
        rows = keep[self.segment_id]
        new_id = (np.cumsum(keep) - 1)[self.segment_id[rows]]
        problem = object.__new__(RadialProblem)
        problem._set(new_id, int(keep.sum()), self.count[keep].astype(np.int64))
        problem.z = self.z[rows]
        problem._moments = self._moments[rows]
        problem._points = self._points[rows]
        problem._noise = None if self._noise is None else self._noise[rows]
        problem._unweighted = None
        problem._xy_r2 = None
        return problem

    def unweighted_scatter(self) -> np.ndarray:
        """The centred scatters with every weight one (computed once)."""
        if self._unweighted is None:
            self._unweighted = self.scatter(np.ones(len(self.z)))[1]
        return self._unweighted

    def _columns(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Contiguous x, y and r^2 of the points (for the geometric factors; computed
        once, every reweighting reads them)."""
        if self._xy_r2 is None:
            points = self._points
            x, y = np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1])
            self._xy_r2 = (x, y, x * x + y * y)
        return self._xy_r2

    def _sums(self, weight: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Per-segment weighted sums of the rows of ``values``.

        Each sum is accumulated in point order, as a sparse segment-by-point
        product does, but without building the matrix at every call (most of the
        cost at a few thousand points)."""
        sums = np.zeros((self.n_segments, values.shape[1]))
        if len(weight):
            sums[self._nonempty] = np.add.reduceat(weight[:, None] * values,
                                                   self._starts, axis=0)
        return sums

    def scatter(self, weight: np.ndarray, noise_var: float = 0.0
                ) -> tuple[np.ndarray, np.ndarray]:
        """Weighted mean (n_segments, 6) and centred scatter (n_segments, 6, 6).

        ``noise_var``: variance (normalised units squared, per coordinate) of the
        point noise, whose share is taken out of the scatters (see
        :meth:`solve`)."""
        sums = self._sums(weight, self._moments)
        total = np.maximum(sums[:, 0], 1e-300)
        mean = sums[:, 1:7] / total[:, None]
        upper = sums[:, 7:]
        if noise_var:
            if self._noise is None:
                points = self._points
                self._noise = _noise_moments(points, np.einsum("ij,ij->i", points, points))
            upper = upper - noise_var * self._sums(weight, self._noise)
        second = np.empty((self.n_segments, 6, 6))
        second[:, _PAIR_ROW, _PAIR_COL] = upper
        second[:, _PAIR_COL, _PAIR_ROW] = upper
        return mean, second - total[:, None, None] * mean[:, :, None] * mean[:, None, :]

    def residual(self, k: np.ndarray, mean: np.ndarray, scatter: np.ndarray,
                 lines: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Signed distance (normalised units) of every point to its segment's line
        (``lines``: :func:`_lines` of ``k`` and ``scatter``, if already computed)."""
        normal, _ = _lines(k, scatter) if lines is None else lines
        z = self.z
        lifted_mean = mean[:, 0:2] + k[0] * mean[:, 2:4] + k[1] * mean[:, 4:6]
        # n . (K z - K mean), column by column: segments are contiguous runs of
        # points, so np.repeat spreads the per-segment values, and 1-D products cost
        # a third of an einsum over the six columns.
        counts = self._counts
        return ((z[:, 0] + k[0] * z[:, 2] + k[1] * z[:, 4]) * np.repeat(normal[:, 0], counts)
                + (z[:, 1] + k[0] * z[:, 3] + k[1] * z[:, 5]) * np.repeat(normal[:, 1], counts)
                - np.repeat(np.einsum("ij,ij->i", normal, lifted_mean), counts))

    def segment_terms(self, k: np.ndarray, weight: np.ndarray | None,
                      noise_var: float = 0.0, geometric: bool = False
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Per-segment J^T W J (n_segments, 2, 2) and score (n_segments, 2) at ``k``:
        what :func:`cluster_covariances` sums by cluster.  Computed once, they serve
        every clustering of the same fit (lines, ridge twins, sectors)."""
        weight = np.ones(len(self.z)) if weight is None else weight
        k = np.asarray(k, dtype=float)
        if geometric:
            geometry = _Geometric(self, k, weight)
            segment_bread, score = _segment_terms(k, geometry.scatter)
            return segment_bread, score + geometry.score_correction
        _, scatter = self.scatter(weight, noise_var)
        return _segment_terms(k, scatter)

    def covariances(self, k: np.ndarray, weight: np.ndarray | None,
                    cluster: np.ndarray | None = None, noise_var: float = 0.0,
                    geometric: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Cluster-robust sandwich and one-step jackknife covariances of k
        (:func:`cluster_covariances` of :meth:`segment_terms`).

        Parameters
        ----------
        k : ndarray, shape (2,)
            The fitted (k1, k2).
        weight : ndarray, optional
            The final robust point weights (default all one).
        cluster : ndarray of int, shape (n_segments,), optional
            Cluster of every segment (default: each segment its own).  Segments
            sharing their errors (the two borders of one thin ridge) form one.

        Returns
        -------
        sandwich, jackknife : ndarray, shape (2, 2)

        Notes
        -----
        Sandwich: B^-1 (sum_c s_c s_c^T) B^-1 times G / (G - 1) for G clusters
        (Liang & Zeger 1986).  Jackknife: without cluster c the optimum moves to
        k + (B - B_c)^-1 s_c (B: J^T W J of all segments, B_c and s_c: the
        cluster's share of it and its score; the scores sum to zero at k); the
        covariance of these moves times (G - 1) / G is the one-step jackknife
        (B. Efron, C. Stein, Annals of Statistics 9(3), 1981,
        doi:10.1214/aos/1176345462; the cluster form of MacKinnon & White's HC3,
        J. Econometrics 29, 1985, doi:10.1016/0304-4076(85)90158-7).  Unlike the
        sandwich it weighs a cluster that alone holds k in place (a lone long line
        near the corner) by how far k moves without it.
        """
        return cluster_covariances(self.segment_terms(k, weight, noise_var, geometric),
                                   cluster)

    def solve(
        self, k_start: np.ndarray, *, pixels_per_unit: float, robust_scale_px: float,
        max_iterations: int = 100, tolerance: float = 1e-7,
        weight_updates: int | None = None, weight: np.ndarray | None = None,
        noise_var: float = 0.0, geometric: bool = False,
    ) -> RadialFit:
        """Reweighted Gauss-Newton from ``k_start``; see :func:`fit_radial_distortion`.

        ``weight``: starting point weights (default all one).

        ``noise_var``: the variance of the point noise (per coordinate, normalised
        units squared), taken out of every segment's scatter.  The regressors of
        the fit (p r^2, p r^4) are computed from noisy points, so the least-squares
        k is attenuated towards 0 by a term that grows with sigma^2 (errors in
        variables): on straight synthetic lines with 0.2 / 0.4 px of noise at
        1000 px per unit, -0.16 / -0.69 px at r = 0.75, up to 1.8 stated sigma.
        Each point adds sigma^2 J J^T to its segment's scatter of z (J = dz/dp), so
        that expectation is subtracted (a corrected score, as K. Kanatani's
        renormalisation does for conics: "Statistical Optimization for Geometric
        Computation", Elsevier 1996, ch. 9); the bias then falls to +0.03 / +0.06 px
        (within its standard error).
        """
        k = np.asarray(k_start, dtype=float)
        weight = np.ones(len(self.z)) if weight is None else weight
        # Geometric residuals: the robust weight times each point's 1 / |J^T n|^2,
        # from the first reweighting on (its weights then come from geometric
        # residuals too), or from the start when there is none.
        geometry = _Geometric(self, k, weight) if geometric and weight_updates == 0 else None
        mean, scatter = (geometry.mean, geometry.scatter) if geometry else self.scatter(
            weight, noise_var)
        # The segment lines of (k, scatter) once computed, for every use until
        # either changes (a Gauss-Newton step and a reweighting both need them).
        lines = None if geometry is None else geometry.lines
        success = False
        updates = 0
        for _ in range(max_iterations):
            step, _, _ = _gauss_newton(k, scatter, None if geometry is None
                                       else geometry.score_correction, lines)
            k = k + step
            lines = None
            if not np.all(np.isfinite(k)):
                break
            reweighted = weight_updates is None or updates < weight_updates
            if reweighted:
                lines = _lines(k, scatter)
                # soft-L1 IRLS weight rho'(z), z = (r / scale)^2.
                residual_px = pixels_per_unit * self.residual(k, mean, scatter, lines)
                stretch = _stretch(self, k, scatter, lines) if geometric else None
                if stretch is not None:
                    residual_px = residual_px * np.sqrt(stretch[0])
                weight = 1.0 / np.sqrt(1.0 + (residual_px / robust_scale_px) ** 2)
                updates += 1
                # The geometric factors follow k with the robust weights (both from
                # geometric residuals, so that they belong to one cost); between
                # updates both stay fixed: the correction cancels the noise term to
                # first order wherever the factors were taken near the optimum.
                if stretch is not None:
                    geometry = _Geometric(self, k, weight, stretch)
                    mean, scatter, lines = geometry.mean, geometry.scatter, geometry.lines
                else:
                    mean, scatter = self.scatter(weight, noise_var)
                    lines = None
            if reweighted and weight_updates is not None:
                continue
            if np.max(np.abs(step)) <= tolerance:
                success = True
                break
        lines = _lines(k, scatter) if lines is None else lines
        residual_px = pixels_per_unit * self.residual(k, mean, scatter, lines)
        if geometry is not None:
            residual_px = residual_px * np.sqrt(geometry.factor)
        _, bread, score = _gauss_newton(k, scatter, None if geometry is None
                                        else geometry.score_correction, lines)
        meat = score.T @ score
        small_sample = self.n_segments / max(self.n_segments - 1, 1)
        try:
            bread_inv = np.linalg.inv(bread)
            covariance = small_sample * bread_inv @ meat @ bread_inv
        except np.linalg.LinAlgError:
            covariance = np.full((2, 2), np.inf)
        segment_rms = np.sqrt(np.bincount(self.segment_id, residual_px**2, self.n_segments)
                              / np.maximum(self.count, 1.0))
        return RadialFit(k=k, covariance=covariance, residual_px=residual_px,
                         segment_rms_px=segment_rms, success=success, weight=weight)


def cluster_covariances(terms: tuple[np.ndarray, np.ndarray],
                        cluster: np.ndarray | None = None,
                        min_remaining_information: float = 0.0,
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Sandwich and one-step jackknife covariances of k from per-segment terms
    (:meth:`RadialProblem.segment_terms`), segments summed by ``cluster`` (default:
    each its own); see :meth:`RadialProblem.covariances`.

    ``min_remaining_information``: a cluster whose removal leaves less than this
    fraction of the information about k in some direction (the largest generalised
    eigenvalue lambda of its information against the total exceeds
    1 - this) gives no jackknife replicate: without it k is not identified, and the
    one-step move (H - H_g)^-1 s_g, magnified by 1 / (1 - lambda), measures the
    near-singularity, not the cluster's influence.  The jackknife is then taken
    over the other clusters.  0 (default) keeps every cluster.
    """
    segment_bread, score = terms
    if cluster is not None:
        n_clusters = int(cluster.max()) + 1 if len(cluster) else 0
        cluster_bread = np.zeros((n_clusters, 2, 2))
        cluster_score = np.zeros((n_clusters, 2))
        np.add.at(cluster_bread, cluster, segment_bread)
        np.add.at(cluster_score, cluster, score)
        segment_bread, score = cluster_bread, cluster_score
    n = len(score)
    bread = segment_bread.sum(axis=0)
    infinite = np.full((2, 2), np.inf)
    try:
        bread_inv = np.linalg.inv(bread)
        moves = np.linalg.solve(bread[None] - segment_bread, score[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        return infinite, infinite
    sandwich = n / max(n - 1, 1) * bread_inv @ (score.T @ score) @ bread_inv
    if min_remaining_information > 0 and n:
        moves = moves[_identified_without(segment_bread, bread, min_remaining_information)]
        n = len(moves)
        if n == 0:
            return sandwich, np.zeros((2, 2))
    deviation = moves - moves.mean(axis=0)
    return sandwich, (n - 1) / max(n, 1) * deviation.T @ deviation


def _identified_without(cluster_bread: np.ndarray, bread: np.ndarray,
                        min_remaining: float) -> np.ndarray:
    """Boolean per cluster: does leaving it out keep at least ``min_remaining`` of
    the information about k in every direction?  The largest eigenvalue of
    H^-1/2 H_g H^-1/2 is the share of some direction's information held by the
    cluster alone."""
    values, vectors = np.linalg.eigh(bread)
    inverse_root = (vectors / np.sqrt(np.maximum(values, 1e-300))) @ vectors.T
    share = np.linalg.eigvalsh(inverse_root @ cluster_bread @ inverse_root)[:, -1]
    return share <= 1.0 - min_remaining


class _Geometric:
    """The fit's cost in distorted-image pixels (a Sampson-type geometric error).

    The residual of a point is measured in the undistorted geometry, r = n . p_u - c,
    but the point noise lives in the photo: r varies by |J^T n| per unit of noise
    across the line (J = dp_u/dp, the Jacobian of the undistortion).  More barrel
    correction stretches the periphery and its noise, so the plain cost favours
    smaller k: its expectation holds sigma^2 sum |J^T n|^2, which grows with k
    (the same term that makes the regressors p r^2, p r^4 noisy).  Dividing every
    squared residual by |J^T n|^2 gives the first-order distance in the photo
    (P. D. Sampson, "Fitting conic sections to 'very scattered' data", Computer
    Graphics and Image Processing 18, 1982, doi:10.1016/0146-664X(82)90101-0;
    R. Hartley, A. Zisserman, "Multiple View Geometry", 2nd ed., section 4.2.6), whose
    noise share is sigma^2 per point whatever k: no estimate of sigma is needed.

    The factors s = 1 / |J^T n|^2 depend on k, so the gradient of
    sum w s r^2 / 2 holds, beside the scatter-based score sum w s r dr/dk, the term
    sum w r^2 ds/dk / 2 (``score_correction``, per segment); leaving it out would
    leave the bias in place.  The Gauss-Newton matrix keeps only the first part.

    Parameters
    ----------
    problem : RadialProblem
    k : ndarray, shape (2,)
    weight : ndarray, shape (n_points,)
        Robust weights.
    stretch : tuple, optional
        :func:`_stretch` at ``k``, if already computed.
    """

    def __init__(self, problem: RadialProblem, k: np.ndarray, weight: np.ndarray,
                 stretch: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None):
        self.factor, dq1, dq2 = _stretch(problem, k) if stretch is None else stretch
        self.mean, self.scatter = problem.scatter(weight * self.factor)
        self.lines = _lines(k, self.scatter)
        residual = problem.residual(k, self.mean, self.scatter, self.lines)
        # ds/dk = -dq / q^2; the correction is sum w r^2 ds/dk / 2 per segment.
        share = -0.5 * weight * residual**2 * self.factor**2
        segment, n_segments = problem.segment_id, problem.n_segments
        self.score_correction = np.stack([np.bincount(segment, share * dq1, n_segments),
                                          np.bincount(segment, share * dq2, n_segments)],
                                         axis=1)


def _stretch(problem: RadialProblem, k: np.ndarray, scatter: np.ndarray | None = None,
             lines: tuple[np.ndarray, np.ndarray] | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per point 1 / |J^T n|^2 and the k-derivatives of |J^T n|^2 (n: the normal of
    the point's segment line under ``scatter``, default the unweighted scatters;
    ``lines``: :func:`_lines` of ``k`` and ``scatter``, if already computed)."""
    if scatter is None:
        # The factors depend on the line directions only weakly; the unweighted
        # scatters (kept by the problem) give them well enough for a first step.
        scatter = problem.unweighted_scatter()
    normal, _ = _lines(k, scatter) if lines is None else lines
    x, y, r2 = problem._columns()
    counts = problem._counts
    across = x * np.repeat(normal[:, 0], counts) + y * np.repeat(normal[:, 1], counts)
    # J = a I + b p p^T, so |J^T n|^2 = a^2 + c (p . n)^2 with c = b (2a + b r^2);
    # a = 1 + k1 r^2 + k2 r^4, b = 2 k1 + 4 k2 r^2.  One-dimensional arrays
    # throughout: at a few thousand points (n, 2) einsums cost more than this.
    a = 1.0 + r2 * (k[0] + k[1] * r2)
    b = 2.0 * k[0] + 4.0 * k[1] * r2
    t = across * across
    q = a * a + b * (2.0 * a + b * r2) * t
    # dq/dk_j = 2 a da_j + t (db_j (2a + b r^2) + b (2 da_j + db_j r^2)), with
    # (da, db) = (r^2, 2) for k1 and (r^4, 4 r^2) for k2.
    two_a_b = 2.0 * a + 2.0 * b * r2
    dq1 = 2.0 * a * r2 + t * (2.0 * two_a_b + 2.0 * b * r2)
    dq2 = r2 * (2.0 * a * r2 + t * (4.0 * two_a_b + 2.0 * b * r2))
    return 1.0 / np.maximum(q, 1e-12), dq1, dq2


def _noise_moments(points: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """Upper triangle of J J^T per point, J = dz/dp (6x2) for z = (p, p r^2, p r^4):
    the covariance of z per unit of isotropic point noise, to first order."""
    outer = points[:, :, None] * points[:, None, :]
    identity = np.eye(2)
    jacobian = np.concatenate([
        np.broadcast_to(identity, outer.shape),
        r2[:, None, None] * identity + 2.0 * outer,
        (r2 * r2)[:, None, None] * identity + 4.0 * r2[:, None, None] * outer], axis=1)
    product = jacobian @ np.swapaxes(jacobian, 1, 2)
    return product[:, _PAIR_ROW, _PAIR_COL]


def _lift(k: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """K^T v for K = [I, k1 I, k2 I] (2x6): the 6-vector with (K^T v) . z = v . p_u."""
    return np.concatenate([vector, k[0] * vector, k[1] * vector], axis=1)


def _lines(k: np.ndarray, scatter: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normal and direction of each segment's undistorted TLS line."""
    lift = np.array([[1.0, 0.0], [0.0, 1.0], [k[0], 0.0], [0.0, k[0]], [k[1], 0.0],
                     [0.0, k[1]]])
    # Scatter of the undistorted points, K C K^T.
    s = lift.T @ (scatter @ lift)
    angle = 0.5 * np.arctan2(2.0 * s[:, 0, 1], s[:, 0, 0] - s[:, 1, 1])
    # Filled in place: this runs at every Gauss-Newton step on a few dozen rows,
    # where building arrays costs more than the arithmetic.
    cos, sin = np.cos(angle), np.sin(angle)
    direction = np.empty((len(angle), 2))
    direction[:, 0], direction[:, 1] = cos, sin
    normal = np.empty((len(angle), 2))
    normal[:, 0], normal[:, 1] = -sin, cos
    return normal, direction


def _segment_terms(k: np.ndarray, scatter: np.ndarray,
                   lines: tuple[np.ndarray, np.ndarray] | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Per-segment J^T W J (n_segments, 2, 2) and score J^T W r (n_segments, 2)."""
    """Kaufman Gauss-Newton step, J^T W J, and per-segment scores from the scatters.

    With r = g.z (g = K^T n), the k-derivatives e_j.z (e_j: the normal n placed in
    the p r^2 or p r^4 block) and the along-line coordinate t = f.z (f = K^T d), the
    projected Jacobian is e_j.z - c_j t with c_j = (e_j C f) / (f C f); f C g = 0
    because n and d are eigenvectors of the line scatter K C K^T.  All the forms
    are entries of one Gram matrix V^T C V, V = [g, f, e_1, e_2].
    """
    normal, direction = _lines(k, scatter) if lines is None else lines
    # V (s, 6, 4), its columns g = K^T n, f = K^T d, e_1, e_2 written block by block.
    vectors = np.zeros((len(normal), 6, 4))
    for block, factor in enumerate((1.0, k[0], k[1])):
        rows = slice(2 * block, 2 * block + 2)
        vectors[:, rows, 0] = normal if block == 0 else factor * normal
        vectors[:, rows, 1] = direction if block == 0 else factor * direction
    vectors[:, 2:4, 2] = normal
    vectors[:, 4:6, 3] = normal
    gram = np.swapaxes(vectors, 1, 2) @ (scatter @ vectors)  # (s, 4, 4)
    f_c_f = np.maximum(gram[:, 1, 1], 1e-300)
    e_c_f = gram[:, 2:, 1]
    score = gram[:, 2:, 0]
    bread = gram[:, 2:, 2:] - e_c_f[:, :, None] * e_c_f[:, None, :] / f_c_f[:, None, None]
    return bread, score


def _gauss_newton(k: np.ndarray, scatter: np.ndarray,
                  score_correction: np.ndarray | None = None,
                  lines: tuple[np.ndarray, np.ndarray] | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Kaufman Gauss-Newton step, J^T W J, and per-segment scores from the scatters
    (plus ``score_correction`` per segment, the geometric cost's extra gradient;
    ``lines``: :func:`_lines` of ``k`` and ``scatter``, if already computed)."""
    segment_bread, score = _segment_terms(k, scatter, lines)
    if score_correction is not None:
        score = score + score_correction
    bread = segment_bread.sum(axis=0)
    return _solve_2x2(bread, score.sum(axis=0), negate=True), bread, score


def _solve_2x2(matrix: np.ndarray, rhs: np.ndarray, negate: bool = False) -> np.ndarray:
    """``matrix^-1 rhs`` (negated on request) for one 2x2 system, NaN if singular.

    Written out because a Gauss-Newton step solves dozens of these per photo, where
    ``np.linalg.solve``'s set-up costs far more than the arithmetic; its error, like
    LU's, is the condition number times the rounding error."""
    (a, b), (c, d) = matrix.tolist()
    g0, g1 = rhs.tolist()
    det = a * d - b * c
    if det == 0.0 or not math.isfinite(det):
        return np.full(2, np.nan)
    if negate:
        g0, g1 = -g0, -g1
    return np.array([(d * g0 - b * g1) / det, (a * g1 - c * g0) / det])
