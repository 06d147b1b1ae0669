"""Decode the primary image of a HEIF/HEIC file (iPhone photos) to an 8-bit RGB raster.

HEIF (ISO/IEC 23008-12) stores images as *items* of an ISO base media file
(ISO/IEC 14496-12): the ``meta`` box lists the items, their properties (``ispe``
size, ``pixi`` bit depth, ``irot``/``imir``/``clap`` transformations) and where
their coded data lie (``iloc`` extents, usually in ``mdat``). HEVC decoding is
done by libheif through ``pillow_heif``; this module only applies lensprint's
forensic policy around it (see :mod:`lensprint.worker.analysis.imagefile`):

- only the *primary* item (``pitm``, ISO/IEC 14496-12 section 8.11.4) is decoded;
  thumbnails, depth maps, auxiliary images and burst/sequence frames are ignored;
- the size is read from the container (libheif parses ``meta`` without decoding
  any pixel: ``pillow_heif.open_heif`` is lazy) and checked against
  ``max_pixels`` before the HEVC data are decoded;
- a file whose top-level boxes or item extents run past its end is refused as
  ``"truncated"``, anything else libheif rejects as ``"decode_failed"``;
- decoding reads the bytes already in memory; nothing is written to disk.

Orientation
-----------
libheif applies the primary item's transformative properties (``clap`` crop,
``irot`` rotation, ``imir`` mirror; ISO/IEC 23008-12 section 6.5) when decoding,
and pillow_heif has no option to switch this off (its decoder calls libheif with
default decoding options; neither ``open_heif`` nor ``pillow_heif.options`` expose
``ignore_transformations``). The raster is therefore the *displayed* one, unlike
JPEG where lensprint ignores the EXIF orientation. This does not affect the measurements:

- ``irot`` rotates by multiples of 90 degrees and ``imir`` mirrors about an axis
  through the image centre. The radial distortion model puts its centre at the
  image centre and normalises the radius by half the shorter side; both are
  unchanged by such a rotation or mirror, so the fitted k1, k2 are the same as
  on the coded raster.
- ``clap`` crops away the encoder's padding to whole coding blocks (the coded
  picture is larger than the image; pillow_heif's own encoder, for instance,
  codes a 40x24 image in a 64x64 picture). The uncropped raster would hold
  padding, not sensor data, so the crop is wanted.

The EXIF orientation tag of a HEIF file is informative only (ISO/IEC 23008-12
Annex A) and, as for every format, is never applied.
"""

from __future__ import annotations

import struct

import numpy as np
import pillow_heif

from lensprint.worker.analysis.errors import AnalysisError
from lensprint.worker.analysis.imagefile import (
    DecodedImage,
    ImageWarning,
    bit_depth_warning,
    check_pixel_budget,
)

# lensprint parallelises by processes, one per core (see worker/threads.py): libheif's
# own tile-decoding threads would only contend with the other workers for the cores.
pillow_heif.options.DECODE_THREADS = 1

# What libheif's container parser reports when an item's iloc extent or a box lies
# beyond the end of the input: the file was cut short. (Its generic "Unexpected end of
# file" is not enough: libheif 1.18 also reports it when the HEVC decoder runs out of a
# garbage stream inside an intact file.)
_END_OF_DATA_MESSAGES = ("outside of file bounds", "insufficient input data")

# pillow_heif documents these for open_heif and lazy decoding (ValueError: invalid
# input, EOFError: corrupted data, SyntaxError: unsupported feature, RuntimeError:
# other libheif errors, OSError: out of memory).
_LIBHEIF_ERRORS = (ValueError, EOFError, SyntaxError, RuntimeError, OSError)


def read_heif_dimensions(data: bytes) -> tuple[int, int] | None:
    """Width and height of the primary image, from the container only.

    Parameters
    ----------
    data : bytes
        The whole HEIF file.

    Returns
    -------
    tuple of int or None
        ``(width, height)`` as displayed, i.e. the ``ispe`` size after the
        ``clap``/``irot`` transformations (ISO/IEC 23008-12 section 6.5.3); None
        when the ``meta`` box cannot be parsed or states no primary image.
    """
    try:
        heif = pillow_heif.open_heif(data)
        width, height = heif.size
    except (*_LIBHEIF_ERRORS, IndexError):
        return None
    if width <= 0 or height <= 0:
        return None
    return width, height


def decode_heif(data: bytes, *, max_pixels: int) -> DecodedImage:
    """Decode the primary image of a HEIF file to an 8-bit RGB raster.

    Parameters
    ----------
    data : bytes
        The whole HEIF/HEIC file, as read from the evidence (not modified).
    max_pixels : int
        Largest ``width * height`` accepted, checked against the container's
        stated size before the coded data are decoded.

    Returns
    -------
    DecodedImage
        ``format`` ``"heic"``, RGB uint8 pixels of the primary image (read-only),
        with a ``"bit_depth_reduced"`` warning when the image stores more than 8
        bits per sample (10-bit iPhone HDR photos). An alpha plane is dropped.

    Raises
    ------
    AnalysisError
        With ``code`` ``"truncated"`` (a box or an item's data extends past the
        end of the file), ``"too_many_pixels"`` or ``"decode_failed"``.
    """
    box_problem = _top_level_box_problem(data)
    if box_problem is not None:
        raise AnalysisError(f"truncated heic: {box_problem}", code="truncated")
    try:
        heif = pillow_heif.open_heif(data, convert_hdr_to_8bit=True)
    except _LIBHEIF_ERRORS as error:
        raise _analysis_error("container could not be read", error) from error
    if len(heif) == 0:
        raise AnalysisError("heic file holds no image item", code="decode_failed")
    width, height = heif.size
    if width <= 0 or height <= 0:
        raise AnalysisError(f"heic states an image size of {width}x{height}", code="decode_failed")
    check_pixel_budget(width, height, max_pixels)
    bit_depth = int(heif.info.get("bit_depth", 8))
    # Monochrome HEVC (4:0:0) opens as L or LA, or as I;16 at more than 8 bits.
    greyscale = heif.mode.split(";")[0] in ("L", "LA", "I")

    try:
        pixels = _decode_pixels(heif)
    except _LIBHEIF_ERRORS as error:
        raise _analysis_error("primary image could not be decoded", error) from error
    if pixels.shape[:2] != (height, width):
        raise AnalysisError(
            f"decoded raster {pixels.shape[1]}x{pixels.shape[0]} differs from the "
            f"container's {width}x{height}",
            code="decode_failed",
        )
    rgb = _to_rgb8(pixels)
    rgb.flags.writeable = False

    warnings: list[ImageWarning] = []
    if bit_depth > 8:
        warnings.append(bit_depth_warning(bit_depth))
    return DecodedImage(
        rgb=rgb,
        width=width,
        height=height,
        format="heic",
        greyscale=greyscale,
        warnings=tuple(warnings),
    )


def _decode_pixels(heif: pillow_heif.HeifFile) -> np.ndarray:
    """Run libheif's HEVC decode of the primary image (the expensive step)."""
    return np.asarray(heif)


def _to_rgb8(pixels: np.ndarray) -> np.ndarray:
    """(H, W), (H, W, 2|3|4) uint8 or uint16 samples to a fresh (H, W, 3) uint8 array."""
    if pixels.dtype == np.uint16:
        # pillow_heif scales 10/12-bit samples to the full 16-bit range: 65535 -> 255.
        pixels = ((pixels.astype(np.uint32) * 255 + 32767) // 65535).astype(np.uint8)
    if pixels.ndim == 2:
        pixels = pixels[:, :, np.newaxis]
    if pixels.shape[2] in (1, 2):  # L or LA: replicate the luminance
        return np.repeat(pixels[:, :, :1], 3, axis=2)
    return np.array(pixels[:, :, :3], dtype=np.uint8, order="C")  # RGB, or RGBA minus alpha


def _analysis_error(what: str, error: Exception) -> AnalysisError:
    """Classify a libheif error: data beyond the end of the file is a truncation."""
    message = str(error).strip() or type(error).__name__
    lowered = message.lower()
    if any(text in lowered for text in _END_OF_DATA_MESSAGES):
        return AnalysisError(f"truncated heic: {what}: {message}", code="truncated")
    if "security limit exceeded" in lowered:
        # Only reachable when max_pixels is set above libheif's own limit (1 gigapixel).
        return AnalysisError(f"heic refused by libheif: {message}", code="too_many_pixels")
    return AnalysisError(f"damaged heic: {what}: {message}", code="decode_failed")


def _top_level_box_problem(data: bytes) -> str | None:
    """Walk the top-level boxes (ISO/IEC 14496-12 section 4.2); say which one is cut off.

    A box header is a 32-bit size and a 4-character type; size 1 means a 64-bit
    ``largesize`` follows, size 0 means the box extends to the end of the file.
    A file cut short always leaves its last box claiming more bytes than remain,
    even when libheif could still decode the primary image from what is left
    (e.g. only the ``Exif`` item's data at the end are missing).
    """
    n = len(data)
    pos = 0
    while pos < n:
        if pos + 8 > n:
            return f"box header at byte {pos} cut off ({n - pos} of 8 bytes)"
        size, box_type = struct.unpack_from(">I4s", data, pos)
        header = 8
        if size == 1:
            if pos + 16 > n:
                return f"64-bit box size at byte {pos} cut off"
            (size,) = struct.unpack_from(">Q", data, pos + 8)
            header = 16
        elif size == 0:
            return None
        if size < header:
            return None  # not a truncation: libheif reports the malformed box
        if pos + size > n:
            name = box_type.decode("latin-1")
            return f"box {name!r} at byte {pos} declares {size} bytes, only {n - pos} remain"
        pos += size
    return None
