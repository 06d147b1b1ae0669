"""Which full-resolution tiles of a photo the ``kharrazi-3`` statistics are taken on.

The 34 statistics of Kharrazi, Sencar and Memon (ICIP 2004) describe the traces a
camera's processing leaves at the pixel scale (demosaicing, sharpening, JPEG
blocking): downscaling the photo would erase them, so ``kharrazi-3`` measures them
on a fixed budget of tiles cut from the full-resolution raster instead
(:func:`select_tiles`).  The cost is then bounded by the budget, not by the
megapixels.

The rule (fixed by :data:`~lensprint.worker.analysis.versions.KHARRAZI_VERSION`)
------------------------------------------------------------------------------
1. **Candidates.** Tiles of ``TILE_SIDE_PX`` square (a side shorter than that
   makes the tile as long as the side) on a grid that covers the frame:
   ``ceil(side / tile)`` tiles along each axis, spread evenly from edge to edge,
   their corners rounded down to a multiple of :data:`TILE_ALIGN_PX` so that every
   tile holds whole JPEG MCUs in the same phase (the 8x8 blocking is what several
   statistics respond to).  An image no larger than one tile is one candidate:
   itself.
2. **Screening**, on every 16th row of the candidate (cheap, and enough for the
   fractions and spreads below):

   * *clipped*: more than :data:`MAX_CLIPPED_FRACTION` of the sampled pixels have a
     channel at or above :data:`CLIP_HIGH_LEVEL` or all channels at or below
     :data:`CLIP_LOW_LEVEL` (blown highlights and crushed shadows carry no sensor
     or demosaicing signal);
   * *flat*: the green channel's standard deviation is below
     :data:`MIN_STD_LEVEL` (a featureless wall or sky: the statistics would
     describe only the JPEG quantisation of a constant);
   * *out of focus*: the tile's focus measure (mean absolute difference of
     horizontally adjacent green pixels) is below :data:`MIN_FOCUS_RATIO` times
     the median focus measure of the candidates that are neither clipped nor flat
     (relative, so that a soft lens or a noisy sensor does not lose all its tiles).

   Candidates that pass none of these tests are *eligible*.
3. **Choice.** When more tiles are eligible than the budget, the eligible tiles in
   raster order are cut into ``budget`` consecutive groups and one tile is drawn
   from each group, so the tiles spread over the frame; the draw is seeded from
   the pixels (:func:`content_seed`), so the same file always gives the same
   tiles.  When fewer are eligible, all of them are taken and the budget is filled
   with the other candidates in decreasing order of focus measure (a photo that is
   mostly sky is still measured on as many pixels as the others); an image with
   fewer candidates than the budget uses all of them.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import cv2
import numpy as np

from lensprint.worker.analysis.kharrazi.scratch_buffers import _thread_scratch

#: Side of a tile in pixels.
TILE_SIDE_PX = 256

#: Tile corners are multiples of this (a JPEG MCU: 16 px at 4:2:0 subsampling).
TILE_ALIGN_PX = 16

#: Tiles measured per image (``kharrazi-3``), chosen by ``bench/kharrazi_budget.py``:
#: Kharrazi-only accuracy against the full frame (kharrazi-2) was -1.1 / -0.3 / -2.6
#: pp at 4 / 8 / 16 tiles on the real set (realdev, 6 cameras, 5 training photos
#: each, 6 splits) and -0.9 / +1.6 / +0.9 pp on the simulated wide3 set: 8 is the
#: smallest budget within 1 pp on both, and costs about one decode at 12 MP.
DEFAULT_TILE_BUDGET = 8

#: A channel at or above this level counts as a blown highlight.
CLIP_HIGH_LEVEL = 250

#: All channels at or below this level count as crushed black.
CLIP_LOW_LEVEL = 5

#: A tile with more clipped pixels than this fraction is not eligible.
MAX_CLIPPED_FRACTION = 0.02

#: A tile whose green standard deviation is below this (levels) is flat.
MIN_STD_LEVEL = 2.0

#: A tile whose focus measure is below this fraction of the median is out of focus.
MIN_FOCUS_RATIO = 0.25

#: Rows of a candidate sampled by the screening (every this-many-th row).
_SCREEN_ROW_STEP = 16

#: 1 for a brightest-channel level that makes a pixel clipped, else 0.
_CLIPPED_LEVEL = np.zeros(256, np.uint8)
_CLIPPED_LEVEL[CLIP_HIGH_LEVEL:] = 1
_CLIPPED_LEVEL[: CLIP_LOW_LEVEL + 1] = 1


@dataclass(frozen=True)
class TileChoice:
    """The tiles chosen for one image.

    Attributes
    ----------
    corners : tuple of (int, int)
        Top-left (row, column) of each tile, in raster order.
    rows, cols : int
        Size of every tile.
    n_candidates, n_eligible : int
        Candidates on the grid, and those that passed the screening.
    """

    corners: tuple[tuple[int, int], ...]
    rows: int
    cols: int
    n_candidates: int
    n_eligible: int

    def cut(self, image: np.ndarray) -> list[np.ndarray]:
        """The tiles of ``image`` (views), in the order of :attr:`corners`."""
        return [image[r:r + self.rows, c:c + self.cols] for r, c in self.corners]


def _axis_starts(length: int, tile: int) -> list[int]:
    """Starts of ``ceil(length / tile)`` tiles spread evenly over ``length``,
    rounded down to :data:`TILE_ALIGN_PX` (the first at 0, the last within
    ``TILE_ALIGN_PX - 1`` px of the far edge)."""
    count = math.ceil(length / tile)
    if count == 1:
        return [0]
    span = length - tile
    return sorted({(round(i * span / (count - 1)) // TILE_ALIGN_PX) * TILE_ALIGN_PX
                   for i in range(count)})


def content_seed(image: np.ndarray) -> int:
    """A seed computed from the pixels (CRC-32 of a sparse sample of them).

    Same pixels, same seed: re-analysing a file chooses the same tiles.
    """
    sample = np.ascontiguousarray(image[::61, ::59])
    return zlib.crc32(sample.tobytes()) ^ (image.shape[0] << 16) ^ image.shape[1]


class _Screening:
    """Box sums over every :data:`_SCREEN_ROW_STEP`-th row of the image, from
    which each candidate's screening statistics cost O(1): per band of rows
    that a row of candidates covers, the column sums of the sampled rows and
    their running sums along the columns (one pass over a sixteenth of the
    rows for all candidates, however many; small tables, so no page faults of
    a full summed-area table)."""

    def __init__(self, image: np.ndarray, row_starts: list[int], rows: int) -> None:
        # A strided view, not a copy: OpenCV takes any row step.
        sample = image[::_SCREEN_ROW_STEP]
        channels = sample.shape[2] if sample.ndim == 3 else 1
        # The planes go into the thread's reused work arrays: fresh ones cost
        # their first-touch page faults, about 3 us a page here (a 12 MP
        # photo's screening touched some 1,900 new pages per call).
        scratch = _thread_scratch()
        shape = sample.shape[:2]
        if channels == 3:
            planes = cv2.split(sample, [scratch(f"screen_plane{k}", shape, np.uint8)
                                        for k in range(3)])
        else:
            planes = [scratch("screen_plane0", shape, np.uint8)]
            np.copyto(planes[0], sample)
        # A channel >= CLIP_HIGH_LEVEL, or all channels <= CLIP_LOW_LEVEL: both
        # depend on the brightest channel only, so one look-up of it gives both.
        if channels == 1:
            brightest = planes[0]
        else:
            brightest = cv2.max(planes[0], planes[1], dst=scratch("screen_brightest", shape,
                                                                  np.uint8))
            cv2.max(brightest, planes[2], dst=brightest)
        clipped = cv2.LUT(brightest, _CLIPPED_LEVEL,
                          dst=scratch("screen_clipped", shape, np.uint8))
        green = planes[1] if channels == 3 else planes[0]
        # Squares of 8-bit levels summed over at most 16 rows are exact in float32.
        squares = cv2.multiply(green, green, dst=scratch("screen_squares", shape),
                               dtype=cv2.CV_32F)
        steps = cv2.absdiff(green[:, 1:], green[:, :-1],
                            dst=scratch("screen_steps", (shape[0], shape[1] - 1), np.uint8))
        self._band = {row: index for index, row in enumerate(row_starts)}
        first = [-(-row // _SCREEN_ROW_STEP) for row in row_starts]  # first sampled row
        last = [-(-(row + rows) // _SCREEN_ROW_STEP) for row in row_starts]
        self._sampled_rows = np.subtract(last, first)
        self._clipped, self._sum, self._square, self._step = (
            self._band_tables(plane, first, last) for plane in (clipped, green, squares, steps))

    @staticmethod
    def _band_tables(plane: np.ndarray, first: list[int], last: list[int]) -> np.ndarray:
        """(bands, columns + 1): per band, the running sums along the columns of
        its sampled rows' column sums, with a leading 0 (float64 sums of
        integers: exact).  All bands' running sums in one call."""
        sums = np.empty((len(first), plane.shape[1]))
        for band, (r0, r1) in enumerate(zip(first, last, strict=True)):
            cv2.reduce(plane[r0:r1], 0, cv2.REDUCE_SUM, dst=sums[band:band + 1],
                       dtype=cv2.CV_64F)
        tables = np.zeros((len(first), plane.shape[1] + 1))
        np.cumsum(sums, axis=1, out=tables[:, 1:])
        return tables

    def statistics(self, corners: list[tuple[int, int]], rows: int,
                   cols: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(clipped, flat, focus measure) of the tiles of that size at ``corners``
        (row, col), as three arrays in the order of the corners; the corners'
        rows must be among the ``row_starts`` given at construction."""
        bands = np.array([self._band[row] for row, _ in corners])
        col = np.array([c for _, c in corners])

        def box(tables: np.ndarray, width: int) -> np.ndarray:
            return tables[bands, col + width] - tables[bands, col]

        sampled = self._sampled_rows[bands]
        n = sampled * cols
        clipped = box(self._clipped, cols) / n
        mean = box(self._sum, cols) / n
        variance = np.maximum(box(self._square, cols) / n - mean * mean, 0.0)
        n_steps = sampled * (cols - 1)
        focus = np.divide(box(self._step, cols - 1), n_steps,
                          out=np.zeros(len(corners)), where=n_steps > 0)
        return clipped > MAX_CLIPPED_FRACTION, np.sqrt(variance) < MIN_STD_LEVEL, focus


def select_tiles(image: np.ndarray, budget: int = DEFAULT_TILE_BUDGET,
                 tile_side: int = TILE_SIDE_PX) -> TileChoice:
    """Choose at most ``budget`` full-resolution tiles by the rule of this module.

    Parameters
    ----------
    image : numpy.ndarray
        H x W x 3 or H x W uint8 raster.
    budget : int
        Largest number of tiles (at least 1).
    tile_side : int
        Tile side in pixels.

    Returns
    -------
    TileChoice
        Deterministic for given pixels.
    """
    if budget < 1:
        raise ValueError(f"budget must be at least 1, got {budget}")
    rows, cols = image.shape[:2]
    tile_rows, tile_cols = min(tile_side, rows), min(tile_side, cols)
    row_starts = _axis_starts(rows, tile_rows)
    corners = [(r, c) for r in row_starts for c in _axis_starts(cols, tile_cols)]
    if len(corners) == 1:
        return TileChoice(tuple(corners), tile_rows, tile_cols, 1, 1)
    screening = _Screening(image, row_starts, tile_rows)
    clipped, flat, focus = screening.statistics(corners, tile_rows, tile_cols)
    usable = np.flatnonzero(~(clipped | flat)).tolist()
    median_focus = float(np.median(focus[usable])) if usable else 0.0
    eligible = [i for i in usable if focus[i] >= MIN_FOCUS_RATIO * median_focus]
    if len(eligible) > budget:
        rng = np.random.default_rng(content_seed(image))
        chosen = [int(group[rng.integers(group.size)])
                  for group in np.array_split(np.array(eligible), budget)]
    else:
        taken = set(eligible)
        others = sorted((i for i in range(len(corners)) if i not in taken),
                        key=lambda i: (-focus[i], i))
        chosen = sorted(eligible + others[:budget - len(eligible)])
    return TileChoice(tuple(corners[i] for i in chosen), tile_rows, tile_cols,
                      len(corners), len(eligible))
