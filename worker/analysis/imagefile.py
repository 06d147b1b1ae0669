"""Decode an image file's bytes, refusing hostile input early.

The container is recognised by its content (magic numbers), never by the file name,
and its structure is walked first (:mod:`~lensprint.worker.analysis.container_layout`):
width and height come from the header before any pixel is decoded, so a file
whose header claims a giant raster is refused before memory is allocated for it.
JPEG, PNG and TIFF are decoded by OpenCV; HEIF/HEIC by
:mod:`lensprint.worker.analysis.heif_decode` (libheif via pillow_heif).

Forensic policy on damaged files
--------------------------------
A JPEG with no End Of Image marker after its scans is refused with code
``"truncated"``. OpenCV (libjpeg) "decodes" such a file by filling the missing
blocks with mid-grey: that flat region would bias every Kharrazi statistic
(wavelet moments, colour correlations) and its edge is a perfectly straight
horizontal line that the distortion fit would take for scene geometry. The same
rule applies to a PNG with no IEND chunk and a TIFF whose strips or tiles point
beyond the end of the file, and to a HEIF file whose boxes or item data run past
its end. Bytes after the end of the image (Sony cameras pad
their files; MPO and Ultra HDR files append further JPEGs) do not change the
decoded raster and only produce a warning.

The EXIF orientation is never applied: distortion is measured on the sensor's
raster, whose centre and axes are what the lens model refers to. (HEIF is the
exception where libheif applies the container's own rotation/mirror properties;
the distortion model is invariant to them, see ``heif_decode``.)
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from lensprint.worker.analysis.container_layout import (
    WALKABLE_FORMATS,
    JpegHeader,
    sniff_format,
    walk_container,
)
from lensprint.worker.analysis.errors import AnalysisError

DEFAULT_MAX_PIXELS = 100_000_000
"""Largest raster decoded by default (100 megapixels, ~300 MB as RGB uint8)."""

DECODABLE_FORMATS = WALKABLE_FORMATS | {"heic"}
"""Formats :func:`decode_image` decodes; other recognised formats are refused."""

@dataclass(frozen=True)
class ImageWarning:
    """Something odd about a file that still decoded to a trustworthy raster.

    Attributes
    ----------
    code : str
        Stable identifier, e.g. ``"data_after_end"``.
    message : str
        Human-readable detail for the examiner.
    """

    code: str
    message: str


@dataclass(frozen=True, eq=False)
class DecodedImage:
    """An image's pixels as stored on the sensor raster (no orientation applied).

    Attributes
    ----------
    rgb : numpy.ndarray
        ``(height, width, 3)`` uint8 array in R, G, B channel order; read-only.
    width, height : int
        Raster size in pixels.
    format : str
        Container recognised from the content: ``"jpeg"``, ``"png"``, ``"tiff"``
        or ``"heic"``.
    greyscale : bool
        True when the file stores a single luminance channel (the three RGB
        channels are then identical copies).
    warnings : tuple of ImageWarning
        Oddities that did not prevent a faithful decode.

    The one decode is shared by every measurement of the file: the Kharrazi
    statistics read ``rgb``; distortion (and the sensor-noise residual) read
    :attr:`luminance`, computed once on first use.
    """

    rgb: np.ndarray
    width: int
    height: int
    format: str
    greyscale: bool
    warnings: tuple[ImageWarning, ...]

    @cached_property
    def luminance(self) -> np.ndarray:
        """``(height, width)`` uint8 luma (ITU-R BT.601 weights, OpenCV's
        ``COLOR_RGB2GRAY``), read-only; computed once and kept with the image."""
        luma = cv2.cvtColor(self.rgb, cv2.COLOR_RGB2GRAY)
        luma.flags.writeable = False
        return luma


def decode_image(data: bytes, *, max_pixels: int = DEFAULT_MAX_PIXELS,
                 jpeg_header: JpegHeader | None = None) -> DecodedImage:
    """Decode an image file's bytes to an RGB raster, refusing damaged or huge files.

    Parameters
    ----------
    data : bytes
        The whole file.
    max_pixels : int, optional
        Largest ``width * height`` accepted; checked against the header before
        any pixel memory is allocated.
    jpeg_header : JpegHeader, optional
        :func:`~lensprint.worker.analysis.container_layout.walk_jpeg_header` of
        these bytes when the caller has it (the structure walk then does not
        read the header segments again; same result).

    Returns
    -------
    DecodedImage
        Sensor-raster pixels (EXIF orientation not applied; for HEIF see
        :mod:`~lensprint.worker.analysis.heif_decode` on orientation), 8 bits per
        channel.

    Raises
    ------
    AnalysisError
        With ``code`` one of ``"not_an_image"``, ``"unsupported_format"``,
        ``"too_many_pixels"``, ``"truncated"`` or ``"decode_failed"``.
    """
    if max_pixels < 1:
        raise ValueError(f"max_pixels must be positive, got {max_pixels}")
    fmt = sniff_format(data[:32])
    if fmt is None:
        raise AnalysisError(
            f"not an image: no known image signature in the first bytes ({len(data)} bytes)",
            code="not_an_image",
        )
    if fmt not in DECODABLE_FORMATS:
        raise AnalysisError(
            f"{fmt} images are recognised but not supported for analysis",
            code="unsupported_format",
        )
    if fmt == "heic":
        return _heif_decode().decode_heif(data, max_pixels=max_pixels)

    layout = walk_container(data, fmt, jpeg_header if fmt == "jpeg" else None)
    if layout.truncated_reason is not None:
        raise AnalysisError(f"truncated {fmt}: {layout.truncated_reason}", code="truncated")
    if layout.corrupt_reason is not None:
        raise AnalysisError(f"damaged {fmt}: {layout.corrupt_reason}", code="decode_failed")
    header = layout.header
    if header is None:
        raise AnalysisError(f"{fmt} header states no image size", code="decode_failed")
    check_pixel_budget(header.width, header.height, max_pixels)

    rgb = _cv2_decode(data)
    if rgb is None:
        raise AnalysisError(f"OpenCV could not decode this {fmt} file", code="decode_failed")
    if rgb.shape[:2] != (header.height, header.width):
        raise AnalysisError(
            f"decoded raster {rgb.shape[1]}x{rgb.shape[0]} differs from the header's "
            f"{header.width}x{header.height}",
            code="decode_failed",
        )
    rgb.flags.writeable = False

    warnings: list[ImageWarning] = []
    if layout.trailing_bytes:
        warnings.append(
            ImageWarning(
                "data_after_end",
                f"{layout.trailing_bytes} bytes follow the end of the image "
                "(camera padding or appended images); ignored",
            )
        )
    if layout.extraneous_bytes:
        warnings.append(
            ImageWarning(
                "extraneous_bytes",
                f"{layout.extraneous_bytes} junk bytes between header segments; skipped",
            )
        )
    if header.bits_per_sample > 8:
        warnings.append(bit_depth_warning(header.bits_per_sample))
    return DecodedImage(
        rgb=rgb,
        width=header.width,
        height=header.height,
        format=fmt,
        greyscale=header.greyscale,
        warnings=tuple(warnings),
    )


def check_pixel_budget(width: int, height: int, max_pixels: int) -> None:
    """Refuse a raster larger than ``max_pixels`` (from its header, before decoding).

    Raises
    ------
    AnalysisError
        With code ``"too_many_pixels"``.
    """
    if width * height > max_pixels:
        raise AnalysisError(
            f"{width}x{height} = {width * height} pixels exceeds the limit of {max_pixels}",
            code="too_many_pixels",
        )


def bit_depth_warning(bits_per_sample: int) -> ImageWarning:
    """The warning for samples of more than 8 bits reduced to 8."""
    return ImageWarning("bit_depth_reduced", f"{bits_per_sample} bits per sample reduced to 8")


def _heif_decode():
    """The HEIF decoder module, imported on first use.

    Imported here, not at the top: ``heif_decode`` builds :class:`DecodedImage`
    from this module (a top-level import would be circular), and a worker that
    never meets a HEIC file does not load libheif.
    """
    from lensprint.worker.analysis import heif_decode

    return heif_decode


def _cv2_decode(data: bytes) -> np.ndarray | None:
    """OpenCV decode to 8-bit RGB, sensor orientation, first frame/page only.

    RGB straight from the codec (``IMREAD_COLOR_RGB``, as fast as BGR): a
    BGR decode and a channel swap cost a quarter to a half of the decode again
    at 12 MP, or a second full-size array.
    """
    flags = cv2.IMREAD_COLOR_RGB | cv2.IMREAD_IGNORE_ORIENTATION
    try:
        return cv2.imdecode(np.frombuffer(data, dtype=np.uint8), flags)
    except cv2.error:
        return None
