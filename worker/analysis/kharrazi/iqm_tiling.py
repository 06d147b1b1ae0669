"""How the IQM passes cut a channel into blocks and strips.

The block-spectral measures of Avcibas et al. (see
:mod:`lensprint.worker.analysis.kharrazi.iqm_features`) work on square blocks of
BLOCK_SIZE_PX; the strip-wise passes work _STRIP_ROWS rows at a time, a whole
number of block rows, so that their temporaries stay in the processor cache.
:func:`_block_means` gives the block means that both
the per-pixel pass (of C - Ĉ) and the block-spectral pass (for centring)
need.
"""

from __future__ import annotations

import cv2
import numpy as np

#: Side of the square blocks of the block-spectral measures (Avcibas et al.: 32).
BLOCK_SIZE_PX = 32

#: Rows of one strip in the strip-wise passes (per-pixel measures, HVS
#: inverse transforms, whole-image spectrum): the strip's temporaries stay in
#: the processor cache.  A multiple of BLOCK_SIZE_PX, so that strips start on
#: block boundaries (the per-pixel pass also takes the block means of C - Ĉ).
_STRIP_ROWS = 96
assert _STRIP_ROWS % BLOCK_SIZE_PX == 0


def _block_means(strip: np.ndarray, n_rows: int, n_cols: int) -> np.ndarray:
    """(n_rows, n_cols) float32 means of the full blocks of a strip (exact box
    means from OpenCV's area resampling at an integer factor)."""
    return cv2.resize(strip, (n_cols, n_rows), interpolation=cv2.INTER_AREA)
