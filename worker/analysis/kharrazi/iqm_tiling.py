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

#: Pixels of one strip of _STRIP_ROWS rows across a 12-megapixel photo (4096
#: columns): a plane no larger than this (a kharrazi-3 tile) is one strip, and
#: the batched passes over many small planes take about this many at a time.
_STRIP_PIXELS = _STRIP_ROWS * 4096

#: Pixels the batched passes over many small planes (the kharrazi-3 tiles:
#: HVS inverse transforms, whole-plane spectra) take at a time: half of
#: _STRIP_PIXELS, so that a strip's products and polar arrays stay in the
#: processor's L2 cache; measured on 24 planes of 256 x 256, one thread, it
#: cut those two passes by about 7-10 % against _STRIP_PIXELS (values change
#: only by the grouping of float64 sums).
_BATCH_STRIP_PIXELS = _STRIP_PIXELS // 2


def _strip_rows(rows: int, cols: int) -> int:
    """Rows per strip of a rows x cols plane: the whole plane when it holds at
    most _STRIP_PIXELS, else _STRIP_ROWS (whole block rows either way)."""
    return rows if rows * cols <= _STRIP_PIXELS else _STRIP_ROWS


def _block_means(strip: np.ndarray, n_rows: int, n_cols: int) -> np.ndarray:
    """(n_rows, n_cols) float32 means of the full blocks of a strip (exact box
    means from OpenCV's area resampling at an integer factor)."""
    return cv2.resize(strip, (n_cols, n_rows), interpolation=cv2.INTER_AREA)
