"""Real edges are not quite straight: a random bend of the scene geometry, smooth
along the edge and jittering at the pixel scale.

Measured on the real photos of ``realdev/sfm`` (``bench/distortion_noise.py``,
per sequence): the residuals of edge points about their fitted lines have a robust
spread of 0.8-3.8e-4 half-diagonals (median 2.4e-4), against 0.8-0.9e-4 on the
simulator's scenes before this bend existed, and about half of it is smooth along
the edge on real photos (the spread of second differences of neighbouring
residuals is 0.44-0.75 of it), against 0.7-0.85 on simulated ones: masonry, wood and
printed edges wander, and optics and processing add their own.  With the smooth bend
alone (sessions 7-8) the scenes measured 1.7-1.9e-4 and a high-frequency share of
0.30-0.43; with the fast part beside it (below) facades, interiors and streets
measure 2.20 / 2.40 / 2.27e-4 and 0.59 / 0.44 / 0.49, against the medians of the
nine real sequences' figures, 2.27e-4 and 0.49
(``bench/results/distortion_noise.json``; the smooth-only figures in
``distortion_noise_smooth-wander.json``).  Such wander is not lens distortion, but it
is what the line fit must cope with: residuals in the undistorted geometry are
magnified by the correction and pull k towards less barrel
(:class:`lensprint.worker.analysis.distortion.radial_fit._Geometric`).  Every
line-rich scene is bent (``dataset.WANDERING_SCENES``): the street scenes since
session 7, the first simulator's facades and interiors since session 8 (they
measured 0.82e-4 and 0.76e-4 with clean edges, a third of real photos'); their
figures before the bend stay in ``bench/results/distortion_distortion-4.json``.

The bend is a displacement of the ideal render's lookup, the sum of two fields drawn
per shot:

* the smooth wander: white noise smoothed by a Gaussian (correlation length
  ``length``, a few hundredths of the half-diagonal), scaled to ``amplitude`` per
  component;
* the fast part (session 8): white noise smoothed over about a pixel
  (``FAST_LENGTH_PX``), scaled to ``fast_amplitude``.  With the smooth wander alone
  the simulated residuals were too smooth: their high-frequency share (spread of
  second differences over the robust spread) was 0.30-0.43 against 0.44-0.75 on real
  photos (median 0.49), and their spread 1.7-1.9e-4 half-diagonals against 0.81-3.96e-4
  (median 2.27e-4).  Real edges jitter at the pixel scale as well (sensor noise,
  demosaicing, JPEG blocks, fine texture of the material).  Both ranges below were
  chosen so that ``bench/distortion_noise.py``'s simulated figures match its real ones
  (``realdev/sfm``), never from the estimator's accuracy on simulated photos.

The fast part is drawn from its own jumped copy of the stream it is given, so the
smooth wander (and everything else the shot draws) is what it was before it existed.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

#: Range of the smooth bend's standard deviation per component, in half-diagonals
#: (1.0-3.0e-4 until the fast part existed).
AMPLITUDE_RANGE = (1.25e-4, 3.75e-4)
#: Range of its correlation length (the Gaussian's sigma), in half-diagonals.
LENGTH_RANGE = (0.01, 0.03)
#: Range of the fast part's standard deviation per component, in half-diagonals.
FAST_AMPLITUDE_RANGE = (0.6e-4, 1.8e-4)
#: Correlation length of the fast part (the Gaussian's sigma), in output pixels: it
#: stands for what happens at the scale of a pixel, whatever the photo's size.
FAST_LENGTH_PX = 1.0


def _smoothed_field(rng: np.random.Generator, width: int, height: int,
                    length_px: float, amplitude_px: float) -> np.ndarray:
    """Gaussian-smoothed white noise with standard deviation ``amplitude_px``."""
    noise = rng.standard_normal((height, width)).astype(np.float32)
    smooth = cv2.GaussianBlur(noise, (0, 0), sigmaX=length_px, sigmaY=length_px,
                              borderType=cv2.BORDER_REFLECT)
    return smooth * np.float32(amplitude_px / max(float(smooth.std()), 1e-12))


def smooth_wander(rng: np.random.Generator, width: int, height: int
                  ) -> tuple[np.ndarray, np.ndarray, dict]:
    """The smooth part of the bend (column, row offsets in pixels) and what was drawn
    (``wiggle_px``, ``wiggle_length_px``)."""
    half_diagonal = math.hypot(width, height) / 2.0
    amplitude = float(rng.uniform(*AMPLITUDE_RANGE)) * half_diagonal
    length = float(rng.uniform(*LENGTH_RANGE)) * half_diagonal
    d_col, d_row = (_smoothed_field(rng, width, height, length, amplitude)
                    for _ in range(2))
    return d_col, d_row, {"wiggle_px": amplitude, "wiggle_length_px": length}


def fast_jitter(rng: np.random.Generator, width: int, height: int
                ) -> tuple[np.ndarray, np.ndarray, dict]:
    """The fast part of the bend (column, row offsets in pixels) and its drawn
    amplitude (``jitter_px``)."""
    half_diagonal = math.hypot(width, height) / 2.0
    amplitude = float(rng.uniform(*FAST_AMPLITUDE_RANGE)) * half_diagonal
    d_col, d_row = (_smoothed_field(rng, width, height, FAST_LENGTH_PX, amplitude)
                    for _ in range(2))
    return d_col, d_row, {"jitter_px": amplitude}


def edge_wiggle(rng: np.random.Generator, width: int, height: int
                ) -> tuple[np.ndarray, np.ndarray, dict]:
    """The random displacement field of one shot (column, row offsets in pixels).

    Parameters
    ----------
    rng : numpy.random.Generator
        The smooth wander draws from it; the fast part from a jumped copy of it
        taken before any draw.
    width, height : int
        Output image size in pixels.

    Returns
    -------
    d_col, d_row : ndarray of float32, shape (height, width)
    applied : dict
        The amplitudes and correlation length drawn, in pixels.
    """
    fast_rng = np.random.Generator(rng.bit_generator.jumped())
    smooth_col, smooth_row, applied = smooth_wander(rng, width, height)
    fast_col, fast_row, fast = fast_jitter(fast_rng, width, height)
    return smooth_col + fast_col, smooth_row + fast_row, {**applied, **fast}
