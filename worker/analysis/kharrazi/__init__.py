"""The 34 Kharrazi, Sencar and Memon (ICIP 2004) image statistics: one signal, one package.

:mod:`~lensprint.worker.analysis.kharrazi.features` holds the feature vector and
its computation, :mod:`~lensprint.worker.analysis.kharrazi.tiles` the choice of
full-resolution tiles (``kharrazi-3``), ``color_features`` the 21 colour
statistics and the ``iqm_*`` modules the 13 image quality measures.  The public
names are re-exported here, so ``from lensprint.worker.analysis.kharrazi import
compute_kharrazi`` is the way in.
"""

from lensprint.worker.analysis.kharrazi.features import (
    FEATURE_NAMES,
    KHARRAZI_VERSION,
    MIN_SIDE_PX,
    KharraziFeatures,
    compute_kharrazi,
    compute_kharrazi_full_frame,
)

__all__ = [
    "FEATURE_NAMES",
    "KHARRAZI_VERSION",
    "MIN_SIDE_PX",
    "KharraziFeatures",
    "compute_kharrazi",
    "compute_kharrazi_full_frame",
]
