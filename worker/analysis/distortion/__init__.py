"""Lens radial distortion k1, k2 of one photo, from its straight lines: one signal, one package.

Devernay & Faugeras, "Straight lines have to be straight" (2001), as used for source
camera identification by Choi, Lam & Wong (Optics Express 14(24), 2006).  The
modules, in the order the estimate runs them:

* :mod:`~lensprint.worker.analysis.distortion.edges`: sub-pixel edge points;
* :mod:`~lensprint.worker.analysis.distortion.chains`: edge chains of a photo
  (reduced-image detection, full-resolution refinement);
* :mod:`~lensprint.worker.analysis.distortion.segments`: chains cut at corners and
  joined across small gaps;
* :mod:`~lensprint.worker.analysis.distortion.grouping`: distant collinear pieces of
  one line, and the twin borders of a thin line;
* :mod:`~lensprint.worker.analysis.distortion.radial_fit`: the k1, k2 fit;
* :mod:`~lensprint.worker.analysis.distortion.selection`: straight segments under the
  current estimate, outliers dropped;
* :mod:`~lensprint.worker.analysis.distortion.uncertainty`: the covariance of k;
* :mod:`~lensprint.worker.analysis.distortion.estimator`: Devernay's loop, and
  :func:`estimate_distortion`, the way in;
* :mod:`~lensprint.worker.analysis.distortion.params`,
  :mod:`~lensprint.worker.analysis.distortion.results`: its settings and answers.
"""

from lensprint.worker.analysis.distortion.estimator import estimate_distortion
from lensprint.worker.analysis.distortion.params import DistortionParams
from lensprint.worker.analysis.distortion.results import (
    DistortionEstimate,
    FailedEstimate,
    LineSupport,
)
from lensprint.worker.analysis.distortion.uncertainty import worst_radius_displacement
from lensprint.worker.analysis.versions import DISTORTION_VERSION

__all__ = [
    "DISTORTION_VERSION",
    "DistortionEstimate",
    "DistortionParams",
    "FailedEstimate",
    "LineSupport",
    "estimate_distortion",
    "worst_radius_displacement",
]
