"""Which part of the sensor a fingerprint covers, and which photos it can be compared with.

A fingerprint is estimated on a central crop of the sensor's raster (the scorer's
cost grows with its pixel count, and so does the PCE). A photo is comparable only
when its raster has the sensor's full size in either orientation: a photo resized
or cropped in camera (digital zoom, another output size) carries the pattern at
another scale or place, and a low PCE there says nothing about its source.
"""

from __future__ import annotations

from dataclasses import dataclass

CROP_SIZE = 1536
"""Side of the central crop, in pixels (chosen on the real phones of
``realdev/prnu``: see ``bench/prnu.py``)."""


def crop_length(length: int, size: int) -> int:
    """The crop's extent along an axis of ``length`` pixels.

    At most ``size``, and of the same parity as ``length`` so that the margins on
    both sides are equal: the central crop of a raster rotated by 90, 180 or 270
    degrees is then exactly the rotated central crop.
    """
    extent = min(size, length)
    if (length - extent) % 2:
        extent -= 1
    return extent


@dataclass(frozen=True)
class SensorCrop:
    """The central crop of a sensor raster that a fingerprint covers.

    Attributes
    ----------
    sensor_rows, sensor_cols : int
        Full raster size, in the fingerprint's orientation.
    crop_rows, crop_cols : int
        Size of the central crop.
    """

    sensor_rows: int
    sensor_cols: int
    crop_rows: int
    crop_cols: int

    @classmethod
    def central(cls, rows: int, cols: int, size: int = CROP_SIZE) -> SensorCrop:
        """The central crop of at most ``size`` x ``size`` of a ``rows`` x ``cols`` raster."""
        if rows < 1 or cols < 1:
            raise ValueError(f"raster size must be positive, got {rows}x{cols}")
        return cls(rows, cols, crop_length(rows, size), crop_length(cols, size))

    @property
    def size_text(self) -> str:
        """``"WxH"`` of the sensor raster (width first, as photos are described)."""
        return f"{self.sensor_cols}x{self.sensor_rows}"

    def rotations_for(self, rows: int, cols: int) -> tuple[int, ...]:
        """Quarter turns ``k`` for which ``numpy.rot90(photo, k)`` has the sensor's shape.

        Returns ``(0, 2)`` for a photo of the sensor's shape, ``(1, 3)`` for the
        transposed shape (both when the sensor is square), ``()`` when the photo is
        of another size and so not comparable.
        """
        turns: tuple[int, ...] = ()
        if (rows, cols) == (self.sensor_rows, self.sensor_cols):
            turns += (0, 2)
        if (cols, rows) == (self.sensor_rows, self.sensor_cols):
            turns += (1, 3)
        return turns

    def photo_window(self, rows: int, cols: int) -> tuple[slice, slice]:
        """The central window of a comparable photo (in the photo's own orientation)."""
        transposed = (rows, cols) != (self.sensor_rows, self.sensor_cols)
        crop_rows, crop_cols = ((self.crop_cols, self.crop_rows) if transposed
                                else (self.crop_rows, self.crop_cols))
        top, left = (rows - crop_rows) // 2, (cols - crop_cols) // 2
        return slice(top, top + crop_rows), slice(left, left + crop_cols)
