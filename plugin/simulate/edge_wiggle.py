"""Real edges are not quite straight: a smooth random bend of the scene geometry.

Measured on the real photos of ``realdev/sfm`` (``bench/distortion_noise.py``,
per sequence): the residuals of edge points about their fitted lines have a robust
spread of 0.8-3.8e-4 half-diagonals (median 2.4e-4), against 0.8-0.9e-4 on the
simulator's scenes before this bend existed, and about half of it is smooth along
the edge on real photos (the spread of second differences of neighbouring
residuals is 0.44-0.75 of it), against 0.7-0.85 on simulated ones: masonry, wood and
printed edges wander, and optics and processing add their own.  With the bend the
street scenes measure 1.9e-4 and 0.42.  Such wander is not lens distortion, but it
is what the line fit must cope with: residuals in the undistorted geometry are
magnified by the correction and pull k towards less barrel
(:class:`lensprint.worker.analysis.distortion.radial_fit._Geometric`).  Every
line-rich scene is bent (``dataset.WANDERING_SCENES``): the street scenes since
session 7, the first simulator's facades and interiors since session 8 (they
measured 0.82e-4 and 0.76e-4 with clean edges, a third of real photos'); their
figures before the bend stay in ``bench/results/distortion_distortion-4.json``.

The bend is a displacement of the ideal render's lookup: white noise smoothed by a
Gaussian (correlation length ``length``), scaled to ``amplitude`` per component.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

#: Range of the bend's standard deviation per component, in half-diagonals.
AMPLITUDE_RANGE = (1.0e-4, 3.0e-4)
#: Range of its correlation length (the Gaussian's sigma), in half-diagonals.
LENGTH_RANGE = (0.01, 0.03)


def edge_wiggle(rng: np.random.Generator, width: int, height: int
                ) -> tuple[np.ndarray, np.ndarray, dict]:
    """A smooth random displacement field (column, row offsets in pixels).

    Parameters
    ----------
    rng : numpy.random.Generator
    width, height : int
        Output image size in pixels.

    Returns
    -------
    d_col, d_row : ndarray of float32, shape (height, width)
    applied : dict
        The amplitude and correlation length drawn, in pixels.
    """
    half_diagonal = math.hypot(width, height) / 2.0
    amplitude = float(rng.uniform(*AMPLITUDE_RANGE)) * half_diagonal
    length = float(rng.uniform(*LENGTH_RANGE)) * half_diagonal
    fields = []
    for _ in range(2):
        noise = rng.standard_normal((height, width)).astype(np.float32)
        smooth = cv2.GaussianBlur(noise, (0, 0), sigmaX=length, sigmaY=length,
                                  borderType=cv2.BORDER_REFLECT)
        fields.append(smooth * np.float32(amplitude / max(float(smooth.std()), 1e-12)))
    return fields[0], fields[1], {"wiggle_px": amplitude, "wiggle_length_px": length}
