"""Tunable settings of the distortion estimator and their validation."""

from __future__ import annotations

import math
from dataclasses import dataclass

from lensprint.worker.analysis.errors import AnalysisError


@dataclass(frozen=True)
class DistortionParams:
    """Tunable settings of :func:`estimate_distortion` (defaults chosen by
    ``bench/distortion.py`` and ``bench/distortion_params.py``).

    Measured choice (simulated 1600x1200 A80 / EX-Z4 / Caplio GX photos; sweep on
    seed 77, 10 line-rich + 6 line-poor per camera, results in
    ``bench/results/distortion_params.json``):

    * ``min_length_fraction``: 0.05 / 0.075 / 0.1 / 0.125 / 0.15 of the diagonal gave
      median 0.42 / 0.38 / 0.47 / 0.51 / 0.47 px, p90 1.57 / 1.44 / 1.56 / 1.38 /
      1.15 px, ok 97 / 97 / 97 / 93 / 90 %, time 8.7 / 8.3 / 6.9 / 5.8 / 5.3x decode
      (loaded machine).  Devernay's and Choi's "longer than half the image height"
      (0.3 of the diagonal) leaves too few lines: at 0.25 only 30 % were ok.  0.1
      halves the chains of 0.05 at the same accuracy; 0.15 is faster but ok falls
      to the 90 % target.
    * ``canny_low, canny_high`` 30, 75 (instead of 20, 50): median 0.39 vs 0.47 px,
      same ok, 6.1 vs 6.9x: fewer texture edges to chain.
    * ``join_gap_fraction`` (T1) 0.02 (instead of 0.01): p90 1.04 vs 1.56 px, every
      line-rich truth within 3 sigma (was 97 %).
    * Together, on the headline set (seed 2024, 20 + 10 per camera): median
      0.44 px, p90 1.26 px, ok 100 %, truth within 3 sigma 100 %, line-poor honest
      100 %.
    * ``chain_step_points`` 2 (instead of 1; trim and piece lengths kept in traced
      points), headline set: median 0.45 vs 0.45 px, p90 1.35 vs 1.21 px, ok 100 %,
      within 3 sigma 100 %, honest 100 %; estimator CPU time 28.5 vs 43.7 ms, best
      of 3 (decode 6.9 ms; load average 9 on 2 cores).
    * ``max_points`` 2500 (instead of 6000; line-rich photos have 3000-4000 points
      after thinning), headline set: median 0.42 vs 0.45 px, p90 1.35 vs 1.35 px,
      ok 100 %, within 3 sigma 100 % (median error/sigma 0.68 vs 0.73), honest
      100 %; line-rich CPU time 3.68 vs 3.93 x decode.  The error bars stay honest
      because the covariance treats segments, not points, as the independent units.

    distortion-2 additions, chosen on real photos (``bench/distortion_sfm.py`` over the
    77 registered photos of ``realdev/sfm``; figures: measured of 77, median error
    within the covered radius), reported beside the simulated figures:

    * grouping of distant collinear pieces with ``min_piece_fraction`` 0.025:
      32, 5.0 px (distortion-1: 28, 6.2 px); 0.01: 43, 3.9 px but 2x slower.
    * ``corner_tolerance_fraction`` (1 px fixed before): 0.0007 gave 47, 4.1 px;
      0.001 gave 53, 4.3 px, the large photos (D60, E4200, Redmi) gaining most;
      a fixed 2 / 3 px gave 50 / 52 but hurt the 640x480 Samsung set.
    * ``jackknife_covariance``: truth within 3 stated sigma 60 -> 80 %, median
      error/sigma 2.6 -> 1.9; 45 measured (the honest gate drops 8), 3.8 px.
      Simulated (seed 2024, 20 line-rich per camera): median 0.31 px, p90 0.97 px,
      ok 100 %, truth within 3 sigma 100 %.
    * ``min_piece_fraction`` then 0.025 / 0.015 / 0.01 (with twins counted once):
      44 / 50 / 47 measured, 4.0 / 3.6 / 3.6 px covered, corner 7.0 / 5.2 / 5.0 px,
      within 3 sigma 77 / 80 / 83 %; 0.015 adopted (about 20 % slower than 0.025
      at 4032x3024).  Simulated with it (seed 2024): first scenes 0.21 / 0.89 px
      (median / p90) ok 100 %; with the street scenes 0.28 / 0.89 px ok 99 %.

    distortion-3, chosen on the *tuning* cameras of ``bench/distortion_sfm.py`` only
    (Canon A10, Nikon D60, Redmi 4: 44 photos) and then reported on the held-out
    ones (Nikon E4200, Samsung S20: 33 photos) and the Canon G2 corpus series;
    figures: measured, median error within the covered radius, truth within 3
    stated sigma, tuning / held out:

    * ``sector_jackknife_sectors`` with ``max_uncertainty_px``: 0 and 5 px
      (distortion-2) 20/44, 4.4 px, 75 % / 30/33, 3.5 px, 83 %; 6 and 5 px 12/44,
      3.3 px, 92 %; 8 and 5 px 12/44, 3.3 px, 83 %; 6 and 7.5 px 17/44, 4.9 px,
      88 %; 8 and 10 px 21/44, 4.9 px, 86 %; **6 and 10 px** 20/44, 4.4 px, 90 %,
      held out 32/33, 3.1 px, 97 % (E4200 69 -> 94 %; its photo pairs agreeing
      within 3 combined sigma 60 -> 85 %).  The sector jackknife roughly doubles
      the stated std of photos whose lines disagree by region (curled paper,
      reliefs), so the gate, in stated sigma, rises with it; with the old std
      the 10 px gate alone gave 54/77 at 81 % within 3 sigma.  Simulated (seed
      2024, cached set): k unchanged (new mix 0.29 / 1.00 px, ok 99 %), median
      error/sigma 0.60 -> 0.49, line-poor honest 100 %.
    * ``noise_bias_correction`` (a bias shown on synthetic lines, see
      ``RadialProblem.solve``): tuning 20 -> 22/44 measured, median 4.37 -> 4.31 px,
      within 3 sigma 90 -> 91 % (the A10's median rises 5.1 -> 14.6 px with two more
      photos measured, 17.8 and 23.8 px off; its five others improve or hold); held
      out 32/33, 3.14 -> 3.00 px, within 3 sigma 97 -> 94 %; simulated new mix
      0.286 / 1.00 -> 0.285 / 1.03 px.  Neutral on real photos within their
      scatter, and NOT adopted (off by default): on a 4032x3024 upsampled E4200
      photo of ``bench/distortion_speed.py`` it raised the stated covered-radius
      std from 2.7 to 12.4 px (the corrected scatters can make the jackknife's
      leave-one-out problems nearly singular), which is not understood yet.

    Session 6 (same protocol, ``bench/results/distortion_sfm_ridges.json``):

    * ``ridge_lines`` (thin bars as centre lines, Steger 1998): tuning 20/44,
      median 4.37 -> 4.20 px, within 3 sigma 90 -> 90 %; held out 32/33, 3.14 ->
      2.80 px, 97 -> 97 %; all 52/77, 3.52 -> 3.34 px.  Paired on the photos both
      measure, the *tuning* half gets worse (better on 5 of 19, median 3.84 ->
      4.91 px), the held-out half better (13 of 32, 3.14 -> 2.80 px).  No photo
      gained a measurement (the unmeasured A10 / Redmi scenes have no thin
      straight bars), and the detector about doubles the estimator's time on
      these photos (median 11 -> 22 x a bare decode): NOT adopted (off by
      default).  Taking the bars' Canny borders out of the edges was worse (44/77,
      3.89 px): sharpening halos beside step edges are thin bands too.
    * Sweeps of the error analysis (``bench/distortion_sfm_errors.py``), paired on
      the tuning photos both settings measure, none adopted: ``smoothing_sigma_px``
      0.7 / 1.5: 16 / 15 of 44 measured (20 at 1.0), better on 11 of 15 / 8 of 14;
      ``robust_scale_sigmas`` 4: better on 4 of 20; ``outlier_rms_sigmas`` 4:
      better on 4 of 20; ``min_lines`` 4: no photo gained (they fail the
      uncertainty gate instead).  None moved the clean facade's bias (E4200
      data7: -1.6 to -1.9 px at r = 0.75 under all of them).

    distortion-4 (session 7, same protocol: decided on the tuning cameras, then
    checked once on the held-out ones and on the simulator;
    ``bench/results/distortion_sfm.json`` against ``..._distortion-3.json``):

    * ``geometric_residuals`` (residuals in the photo's pixels, a Sampson-type
      error, :class:`~lensprint.worker.analysis.distortion.radial_fit._Geometric`):
      tuning 20 -> 22/44 measured, median 4.37 -> 4.19 px, paired better on 13 of
      20 (4.37 -> 4.14 px), within 3 sigma 90 -> 95 %; mean signed error at
      r = 0.75 per sequence D60 data2 -2.2 -> -0.4 px, A10 kermit -1.6 -> -0.3,
      D60 data4 -0.8 -> -0.8.  Held out: 32 -> 31/33 (one E4200 photo whose lines
      fill two angular sectors only: the sector jackknife becomes unstable),
      paired better on 24 of 31 (2.91 -> 2.71 px), within 3 sigma 97 -> 94 %;
      S20 -2.5 -> -2.1, E4200 data7 -1.6 -> -1.6.  Line-rich subset 40 -> 39/41,
      3.08 -> 2.97 px.  Repeatability (spread at r = 0.75 over one camera's
      photos) A10 6.4 -> 5.3, D60 3.4 -> 2.7, LC80 3.3 -> 2.4, S20 2.3 -> 2.0,
      E4200 4.8 -> 5.2 px.  The shift is always towards more barrel, as the
      magnification bias predicts, but only 0.05-0.2 px on clean photos
      (E4200 data7: 0.07 px): it is not the clean facade's bias.  Simulated
      (``bench/results/distortion.json``, street scenes with real edge wander):
      see that file; the first simulator's scenes are unchanged within 0.02 px.

    distortion-5 (session 8, same protocol; ``bench/distortion_sfm.py --split tuning``
    for the choice, then the whole bench once):

    * ``sector_min_remaining_information`` 0.005: on the A10 kermit photos one sector
      held 99.8-100 % of the information about some direction of k, and its
      replicate of the sector jackknife stated 32-324 px where the error was 4-5 px
      (``cluster_covariances``).  Tuning: 0 / 0.001 / 0.005 / 0.01 / 0.02 gave
      22 / 23 / 24 / 24 / 24 of 44 measured, median 4.19 / 4.18 / 4.19 / 4.19 / 4.19
      px, truth within 3 sigma 95 / 96 / 96 / 96 / 92 %: at 0.02 an A10 ET photo
      whose far sector holds 98.6 % loses the replicate that keeps its 15.6 px
      error within 3 sigma; 0.005 lies between (log scale) the two.  The two photos
      gained: 4.0 px error / 4.6 px stated, 5.4 / 8.1.  Held out, once: 31 -> 32 of
      33 measured (the E4200 data8 photo that stated 66 px: 3.6 px error, 1.8
      stated), median 2.71 -> 2.93 px, within 3 sigma 94 -> 94 %.  Simulated
      (seed 2024): no photo changes.  The same rule on the line jackknife too (not
      taken): tuning 25 of 44, truth within 3 sigma 92 %: the A10 kermit photo it
      adds states 0.9 px for a 9.5 px error, where one line's replicate was the
      warning.
    * ``bow_sigmas`` (the per-line bow test, :mod:`~lensprint.worker.analysis.
      distortion.bends`), NOT adopted (off): tuning 2 / 2.5 / 3 / 4 / off gave
      20 / 21 / 21 / 22 / 22 of 44 measured, median 4.25 / 4.10 / 4.18 / 4.19 /
      4.19 px, truth within 3 sigma 80 / 86 / 86 / 91 / 95 %.  Every line of a
      real photo bows a little: the spread of bows across one photo's lines
      (median per tuning sequence) is 0.13-0.50 px (Redmi 4: 1.13 px), about as
      large under the true k (0.19-0.39; 1.46 px), against a white-noise standard
      error of one bow of 0.05-0.13 px (0.22 px) (``bench/distortion_sfm_bow.py``),
      so dropping the few worst lines leaves the others' bows and loses coverage.

    Attributes
    ----------
    detection_downsample : int
        Edges are detected and chained on the image reduced at least this many
        times, then refined at full resolution (1: detect at full resolution) ...
    detection_max_side_px : int
        ... and at least enough that the reduced image's longer side is at most
        this: a 4032x3024 photo is reduced 4 times, a 2272x1704 one 2 times.  The
        lines that matter span a good part of the frame (``min_length_fraction``),
        so they are found as well at about 1000 px; the refinement at full
        resolution keeps the accuracy.
    chain_step_points : int
        Every this-many-th point of each traced chain is kept (1: all).  Neighbouring
        edge points carry nearly the same information (their errors are correlated
        over the smoothing width); fewer points make every later stage cheaper.
    smoothing_sigma_px : float
        Gaussian smoothing before the gradient (at the detection scale, and of the
        full-resolution image used for the refinement).
    canny_low, canny_high : float
        Canny hysteresis thresholds on the Sobel gradient magnitude.
    min_length_fraction : float
        Shortest segment kept, as a fraction of the image diagonal: the extent of
        its line, gaps included, when pieces are grouped.
    min_piece_fraction : float
        Shortest edge chain (and straight piece of one, before the loop) considered,
        as a fraction of the diagonal.
    cut_piece_fraction : float
        Shortest piece the loop keeps after cutting chains at corners, as a fraction
        of the diagonal: shorter pieces may still join others into a segment (a
        cornice broken by windows), but alone they carry no curvature.  distortion-2
        counted this length (``min_piece_fraction``) in traced points, which are
        ``detection_downsample`` pixels apart: at its factor 2, 0.015 meant 0.03 of
        the diagonal, the value here, so factor-2 results are unchanged, and a
        larger reduction no longer lengthens the pieces it needs.
    corner_tolerance_px : float
        Polygonal-approximation tolerance: a chain is cut where it leaves the chord
        by more than this (in the undistorted geometry of the current estimate);
        also the tolerance of joins.  At least this many pixels ...
    corner_tolerance_fraction : float
        ... and at least this fraction of the image diagonal: the edge noise of a
        large photo (phone sharpening, JPEG at 8-12 MP) and the bending left by a
        first estimate grow with its size, and a fixed 1 px cuts its long lines
        into pieces too short to keep.
    corner_trim_points : int
        Edge points (as traced, before ``chain_step_points`` thins them) dropped at
        each end of a piece (corners round edges off).
    join_gap_fraction : float
        Devernay's T1: largest gap between pieces joined into one line, as a
        fraction of the image diagonal.
    join_angle_deg : float
        Largest direction difference of pieces joined into one line.
    robust_scale_px : float
        Soft-L1 loss scale of the first fit; later fits use ``robust_scale_sigmas``
        times the robust spread sigma of the residuals.
    robust_scale_sigmas : float
    outlier_rms_sigmas : float
        Segments whose RMS distance to their line exceeds this many sigma (and
        ``outlier_rms_floor_px``) after a fit are dropped as not straight.
    outlier_rms_floor_px : float
    first_outlier_floor_px : float
        The floor in the first round, fitted from k = 0.
    max_iterations : int
        Re-cut/refit rounds at most.
    relative_tolerance : float
        Stop when the RMS error changes by less than this fraction between rounds.
    max_points : int
        Points used by the fit at most (segments are subsampled evenly).
    weight_updates : int
        Robust (soft-L1) reweightings per fit; Gauss-Newton then converges with
        the weights fixed.
    min_lines : int
        Fewer kept segments than this: ``insufficient_lines``.
    min_radius : float
        Largest radius (half-diagonals) reached by kept lines below this:
        ``insufficient_lines`` (k2 and even the sign of k1 are undetermined).
    max_uncertainty_px : float
        One-sigma uncertainty of the displacement at the worst radius the lines
        cover (r up to ``max_radius``) above this: ``insufficient_lines``.  Beyond
        the covered radius the curve is an extrapolation, reported as such
        (``corner_displacement_std_px``, ``corner_extrapolated``), not gated.
    jackknife_covariance : bool
        Take the leave-one-cluster-out covariance of k when it is larger than the
        cluster-robust one (see
        :func:`~lensprint.worker.analysis.distortion.uncertainty.statistical_covariance`).
    noise_bias_correction : bool
        Take the point noise's share (sigma from the last round's residuals) out of
        the fit's scatters: least squares on noisy points attenuates k towards 0
        (:meth:`~lensprint.worker.analysis.distortion.radial_fit.RadialProblem.solve`);
        only with ``geometric_residuals`` off, which removes the same share.
    geometric_residuals : bool
        Measure each point's residual in the photo's pixels (divided by the
        undistortion's stretch across its line, a Sampson-type error) instead of in
        the undistorted geometry, where the correction's own stretching of the
        periphery magnifies the point noise and favours smaller k
        (:class:`~lensprint.worker.analysis.distortion.radial_fit._Geometric`).
        Off, the estimator gives distortion-3's values (within 1e-9).
    sector_jackknife_sectors : int
        Also take the jackknife over this many angular sectors of the frame (each
        segment in the sector of its centroid) when it is larger (0: not).
    sector_min_remaining_information : float
        A sector whose removal leaves less than this fraction of the information
        about k in some direction gives no replicate of the sector jackknife
        (k is not identified without it; see
        :func:`~lensprint.worker.analysis.distortion.radial_fit.cluster_covariances`).
    twin_separation_fraction : float
        Parallel overlapping segments closer than this fraction of the diagonal
        (and at least twice the cut tolerance) are twins, the borders of one thin
        line, and count as one cluster in the uncertainty.
    ridge_lines : bool
        Also take the centre lines of thin dark and bright bars (Steger 1998;
        :mod:`~lensprint.worker.analysis.distortion.ridges`) as line evidence, each
        bar one chain (its Canny borders removed).
    ridge_low, ridge_high : float
        Hysteresis thresholds on the bar's second derivative across it
        (grey levels / px^2, at the detection scale).  A bar much narrower than
        the smoothing sigma = 1 px, of integrated contrast A (grey levels x px),
        gives 0.4 A, and a step of contrast C a gradient of 0.4 C: the defaults,
        ``canny_low / 8`` and ``canny_high / 8`` (the Sobel kernel's factor), take
        a bar where Canny takes a step of the same contrast.
    bow_sigmas : float
        After each fit, also drop segments whose bow along the line (a parabola
        across it, under the fitted k) differs from the median bow by more than this
        many robust spreads (:mod:`~lensprint.worker.analysis.distortion.bends`):
        lines bent in the scene, which the radial model cannot straighten (0: not).
    covered_fraction_corner : float
        Lines reaching this radius (half-diagonals) or beyond make the corner value
        a measurement rather than an extrapolation.
    centre_uncertainty_fraction : float
        Standard deviation of the optical centre's offset from the image centre,
        as a fraction of the larger image side, propagated into k1_std, k2_std
        (0 disables it).
    """

    detection_downsample: int = 2
    detection_max_side_px: int = 1200
    chain_step_points: int = 2
    smoothing_sigma_px: float = 1.0
    canny_low: float = 30.0
    canny_high: float = 75.0
    min_length_fraction: float = 0.1
    min_piece_fraction: float = 0.015
    cut_piece_fraction: float = 0.03
    corner_tolerance_px: float = 1.0
    corner_tolerance_fraction: float = 0.001
    corner_trim_points: int = 2
    join_gap_fraction: float = 0.02
    join_angle_deg: float = 2.0
    robust_scale_px: float = 0.5
    robust_scale_sigmas: float = 2.0
    outlier_rms_sigmas: float = 2.5
    outlier_rms_floor_px: float = 0.05
    first_outlier_floor_px: float = 0.3
    max_iterations: int = 8
    relative_tolerance: float = 1e-3
    max_points: int = 2_500
    weight_updates: int = 3
    min_lines: int = 6
    min_radius: float = 0.6
    max_uncertainty_px: float = 10.0
    centre_uncertainty_fraction: float = 0.005
    covered_fraction_corner: float = 0.95
    jackknife_covariance: bool = True
    twin_separation_fraction: float = 0.002
    sector_jackknife_sectors: int = 6
    sector_min_remaining_information: float = 0.005
    noise_bias_correction: bool = False
    geometric_residuals: bool = True
    ridge_lines: bool = False
    ridge_low: float = 3.75
    ridge_high: float = 9.375
    bow_sigmas: float = 0.0

    def detection_factor(self, n_rows: int, n_cols: int) -> int:
        """The reduction of an image of this size before edge detection."""
        return max(self.detection_downsample,
                   math.ceil(max(n_rows, n_cols) / self.detection_max_side_px))

    def validate(self) -> None:
        """Raise :class:`AnalysisError` naming the first out-of-range parameter."""
        positive = (
            "smoothing_sigma_px", "canny_low", "canny_high", "min_length_fraction",
            "min_piece_fraction", "cut_piece_fraction", "corner_tolerance_px",
            "join_gap_fraction", "robust_scale_px",
            "robust_scale_sigmas", "outlier_rms_sigmas", "outlier_rms_floor_px",
            "first_outlier_floor_px",
            "relative_tolerance", "max_uncertainty_px", "ridge_low", "ridge_high",
        )
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise AnalysisError(f"{name} must be a positive number, got {value!r}",
                                    code="bad_parameter")
        for name in ("max_iterations", "max_points", "min_lines", "detection_downsample",
                     "weight_updates", "chain_step_points", "detection_max_side_px"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise AnalysisError(f"{name} must be an integer >= 1, got {value!r}",
                                    code="bad_parameter")
        if not (isinstance(self.sector_jackknife_sectors, int)
                and self.sector_jackknife_sectors >= 0):
            raise AnalysisError("sector_jackknife_sectors must be an integer >= 0",
                                code="bad_parameter")
        if not (isinstance(self.bow_sigmas, int | float) and math.isfinite(self.bow_sigmas)
                and self.bow_sigmas >= 0):
            raise AnalysisError("bow_sigmas must be a number >= 0", code="bad_parameter")
        if not (isinstance(self.corner_trim_points, int) and self.corner_trim_points >= 0):
            raise AnalysisError("corner_trim_points must be an integer >= 0",
                                code="bad_parameter")
        if self.noise_bias_correction and self.geometric_residuals:
            # Both take the point noise's share out of the cost; together they
            # would take it twice.
            raise AnalysisError("noise_bias_correction needs geometric_residuals=False",
                                code="bad_parameter")
        if self.ridge_low > self.ridge_high:
            raise AnalysisError("ridge_low must be <= ridge_high", code="bad_parameter")
        if self.canny_low > self.canny_high:
            raise AnalysisError("canny_low must be <= canny_high", code="bad_parameter")
        if not 0 < self.min_length_fraction < 1:
            raise AnalysisError("min_length_fraction must be in (0, 1)", code="bad_parameter")
        if not 0 <= self.sector_min_remaining_information < 1:
            raise AnalysisError("sector_min_remaining_information must be in [0, 1)",
                                code="bad_parameter")
        if not 0 <= self.twin_separation_fraction < 0.05:
            raise AnalysisError("twin_separation_fraction must be in [0, 0.05)",
                                code="bad_parameter")
        if not 0 <= self.corner_tolerance_fraction < 0.01:
            raise AnalysisError("corner_tolerance_fraction must be in [0, 0.01)",
                                code="bad_parameter")
        if not 0 <= self.centre_uncertainty_fraction < 0.5:
            raise AnalysisError("centre_uncertainty_fraction must be in [0, 0.5)",
                                code="bad_parameter")
        if not 0 < self.covered_fraction_corner <= 1:
            raise AnalysisError("covered_fraction_corner must be in (0, 1]",
                                code="bad_parameter")
        if not 0 < self.min_radius <= 1:
            raise AnalysisError("min_radius must be in (0, 1]", code="bad_parameter")
        if not 0 < self.join_angle_deg < 90:
            raise AnalysisError("join_angle_deg must be in (0, 90)", code="bad_parameter")



def parse_params(params: dict) -> DistortionParams:
    known = DistortionParams.__dataclass_fields__
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise AnalysisError(f"unknown parameter(s): {', '.join(unknown)}",
                            code="bad_parameter")
    settings = DistortionParams(**params)
    settings.validate()
    return settings
