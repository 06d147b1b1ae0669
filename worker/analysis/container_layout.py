"""An image file's container structure, read without decoding a pixel.

Recognises the format from the content (magic numbers), reads the raster size
from the header, walks the file's structure to find where the image really ends
(truncation, damage, trailing bytes) and reads the JPEG quantisation tables.
Pure byte parsing: no OpenCV, so registration can sniff formats cheaply.
Decoding, and the forensic policy built on these findings, are in
:mod:`~lensprint.worker.analysis.imagefile`.

Formats (byte layouts as specified):

- JPEG: ITU-T T.81 (ISO/IEC 10918-1), Annex B (markers, SOFn, DQT, SOS, EOI).
- PNG: ISO/IEC 15948 / W3C PNG, sections 5.2 (signature) and 11.2.2 (IHDR).
- TIFF: TIFF 6.0, section 2 (header, IFD entries) and section 3 (tags 256-279).
- HEIF/HEIC: ISO/IEC 14496-12 (ISO-BMFF ``ftyp`` box) and ISO/IEC 23008-12
  brands; its boxes are walked by :mod:`~lensprint.worker.analysis.heif_decode`.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

WALKABLE_FORMATS = frozenset({"jpeg", "png", "tiff"})
"""Formats whose structure :func:`walk_container` walks."""

_HEIF_BRANDS = frozenset(
    {b"heic", b"heix", b"heim", b"heis", b"hevc", b"hevx", b"hevm", b"hevs", b"mif1", b"msf1"}
)
_AVIF_BRANDS = frozenset({b"avif", b"avis"})

# JPEG markers (T.81 table B.1).
JPEG_FRAME_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}  # DHT, JPG, DAC excluded
"""The SOFn markers that start a frame header (T.81 table B.1)."""
_STANDALONE_MARKERS = frozenset({0x01, *range(0xD0, 0xD8)})  # TEM, RST0-7
_SOI, _EOI, _SOS, _DQT = 0xD8, 0xD9, 0xDA, 0xDB

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class RasterHeader:
    """What a header says about the raster, read without decoding pixels.

    Attributes
    ----------
    width, height : int
        Raster size in pixels.
    greyscale : bool
        One luminance channel.
    bits_per_sample : int
    """

    width: int
    height: int
    greyscale: bool
    bits_per_sample: int


@dataclass(frozen=True)
class ContainerLayout:
    """Result of walking a container's structure: header plus integrity findings.

    Attributes
    ----------
    header : RasterHeader or None
        None when the file states no usable size.
    truncated_reason : str or None
        Why the file ends before its image does (``truncated``).
    corrupt_reason : str or None
        Why the structure is damaged (``decode_failed``).
    trailing_bytes : int
        Bytes after the end of the image.
    extraneous_bytes : int
        Junk bytes between JPEG segments that libjpeg skips.
    """

    header: RasterHeader | None
    truncated_reason: str | None
    corrupt_reason: str | None
    trailing_bytes: int
    extraneous_bytes: int = 0


@dataclass(frozen=True)
class JpegHeader:
    """One walk of a JPEG's header segments, shared by everything that reads them.

    The container walk (:func:`walk_container`), the quantisation tables
    (:func:`quantization_tables_of`) and the header signature
    (:mod:`~lensprint.worker.analysis.header_signature`) all start from the
    segments before the first scan; :func:`walk_jpeg_header` reads them once per
    file and this record carries them to each.

    Attributes
    ----------
    segments : tuple of (int, bytes)
        As :func:`jpeg_header_segments` returns them.
    complete : bool
        As :func:`jpeg_header_segments` returns it.
    scan_marker_at : int or None
        Offset of the first SOS marker when the walk reached it over segments
        alone (no junk, no stray FF00, no SOI or EOI before it), so the
        container walk may resume there; None otherwise (it then walks from SOI).
    """

    segments: tuple[tuple[int, bytes], ...]
    complete: bool
    scan_marker_at: int | None


def sniff_format(head: bytes) -> str | None:
    """Recognise an image container from its first bytes.

    Parameters
    ----------
    head : bytes
        The first bytes of the file (32 are enough).

    Returns
    -------
    str or None
        ``"jpeg"``, ``"png"``, ``"tiff"``, ``"heic"``, ``"avif"``, ``"webp"``,
        ``"gif"`` or ``"bmp"``; None when the bytes are not a known image format.

    Examples
    --------
    >>> sniff_format(b"\\xff\\xd8\\xff\\xe1")
    'jpeg'
    >>> sniff_format(b"hello") is None
    True
    """
    if head[:3] == b"\xff\xd8\xff":
        return "jpeg"
    if head[:8] == _PNG_SIGNATURE:
        return "png"
    if head[:4] in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"):  # classic and BigTIFF
        return "tiff"
    if head[4:8] == b"ftyp":
        return _sniff_isobmff_brand(head)
    if head[:4] == b"RIFF" and head[8:12] == b"WEBP":
        return "webp"
    if head[:6] in (b"GIF87a", b"GIF89a"):
        return "gif"
    # "BM" alone is too weak (text starting "BM..."): also require the
    # BITMAPINFOHEADER-family size at offset 14 to be one of the defined values.
    if head[:2] == b"BM" and len(head) >= 18:
        (dib_size,) = struct.unpack_from("<I", head, 14)
        if dib_size in (12, 40, 52, 56, 64, 108, 124):
            return "bmp"
    return None


def _sniff_isobmff_brand(head: bytes) -> str | None:
    """Classify an ISO-BMFF ``ftyp`` box by its major and compatible brands."""
    (box_size,) = struct.unpack_from(">I", head, 0)
    brands = [head[8:12]]
    end = min(len(head), box_size) if box_size >= 16 else 16
    brands += [head[i : i + 4] for i in range(16, end - 3, 4)]
    if any(brand in _HEIF_BRANDS for brand in brands):
        return "heic"
    if any(brand in _AVIF_BRANDS for brand in brands):
        return "avif"
    return None


def read_dimensions(data: bytes) -> tuple[int, int] | None:
    """Width and height from the header, without decoding any pixel.

    Parameters
    ----------
    data : bytes
        The whole file (only the header part is read).

    Returns
    -------
    tuple of int or None
        ``(width, height)`` in pixels from the JPEG frame header (SOFn), the PNG
        IHDR chunk, the first TIFF IFD or the HEIF primary item's properties
        (``ispe``, as displayed); None when the format is not one of those or
        the header is missing, damaged or states a zero size.
    """
    fmt = sniff_format(data[:32])
    if fmt == "heic":
        # Imported on use: libheif is loaded only by workers that meet a HEIF file.
        from lensprint.worker.analysis.heif_decode import read_heif_dimensions

        return read_heif_dimensions(data)
    if fmt not in WALKABLE_FORMATS:
        return None
    header = walk_container(data, fmt).header
    if header is None:
        return None
    return header.width, header.height


def walk_container(data: bytes, fmt: str, jpeg_header: JpegHeader | None = None
                   ) -> ContainerLayout:
    """Walk a JPEG, PNG or TIFF file's structure: its header and whether the file
    is complete (see :mod:`~lensprint.worker.analysis.imagefile` for the policy).

    Parameters
    ----------
    data : bytes
        The whole file.
    fmt : str
        One of `WALKABLE_FORMATS`, as :func:`sniff_format` gave it.
    jpeg_header : JpegHeader, optional
        :func:`walk_jpeg_header` of these same bytes, when the caller has it: the
        walk then resumes at the first scan instead of reading the header
        segments again (same result).

    Returns
    -------
    ContainerLayout
    """
    if fmt == "jpeg":
        return _walk_jpeg(data, jpeg_header)
    if fmt == "png":
        return _walk_png(data)
    return _walk_tiff(data)


# --- JPEG -----------------------------------------------------------------------


def _walk_jpeg(data: bytes, jpeg_header: JpegHeader | None = None) -> ContainerLayout:
    """Walk JPEG markers from SOI to EOI (T.81 B.1), through entropy-coded scans.

    Only the first frame header is used: an MPO/Ultra HDR file's further images
    follow the first EOI and count as trailing bytes.  With ``jpeg_header`` the
    walk starts at the first SOS in the state the walk from SOI would have
    there: over plain segments it has skipped nothing (no extraneous bytes),
    seen no scan, and holds the first frame header; when that frame header is
    malformed, or the header walk did not reach a scan, it walks from SOI, so
    every finding and message is the same either way.
    """
    n = len(data)
    header: RasterHeader | None = None
    seen_scan = False
    extraneous_bytes = 0
    pos = 2
    if jpeg_header is not None and jpeg_header.scan_marker_at is not None:
        frames = [p for m, p in jpeg_header.segments if m in JPEG_FRAME_MARKERS]
        header = _jpeg_frame_header(frames[0]) if frames else None
        if header is not None or not frames:
            pos = jpeg_header.scan_marker_at
    while True:
        if pos + 1 >= n:
            return ContainerLayout(header, "no End Of Image marker", None, 0, extraneous_bytes)
        if data[pos] != 0xFF:
            if seen_scan:
                return ContainerLayout(header, None, f"scan data damaged near byte {pos}", 0)
            # libjpeg skips junk between header segments ("extraneous bytes before
            # marker"); outside any scan it cannot change a pixel.
            next_marker = data.find(b"\xff", pos)
            if next_marker < 0:
                return ContainerLayout(header, "no End Of Image marker", None, 0, extraneous_bytes)
            extraneous_bytes += next_marker - pos
            pos = next_marker
            continue
        while pos + 1 < n and data[pos + 1] == 0xFF:  # fill bytes before a marker
            pos += 1
        if pos + 1 >= n:
            return ContainerLayout(header, "no End Of Image marker", None, 0)
        marker = data[pos + 1]
        if marker == _EOI:
            end = pos + 2
            return ContainerLayout(header, None, None, n - end, extraneous_bytes)
        if marker in _STANDALONE_MARKERS:
            pos += 2
            continue
        if marker == 0x00 and not seen_scan:  # libjpeg discards a stray FF00 likewise
            extraneous_bytes += 2
            pos += 2
            continue
        if marker == _SOI or marker == 0x00:
            reason = f"unexpected marker 0xFF{marker:02X} at byte {pos}"
            return ContainerLayout(header, None, reason, 0)
        if pos + 4 > n:
            return ContainerLayout(header, "segment header cut off", None, 0)
        (length,) = struct.unpack_from(">H", data, pos + 2)
        if length < 2:
            return ContainerLayout(header, None, f"segment length {length} at byte {pos}", 0)
        end = pos + 2 + length
        if end > n:
            return ContainerLayout(header, f"segment 0xFF{marker:02X} runs past the end", None, 0)
        if marker in JPEG_FRAME_MARKERS and header is None:
            header = _jpeg_frame_header(data[pos + 4 : end])
            if header is None:
                return ContainerLayout(None, None, f"malformed frame header at byte {pos}", 0)
        pos = end
        if marker == _SOS:
            seen_scan = True
            if header is None:
                return ContainerLayout(None, None, "scan before any frame header", 0)
            pos = _skip_entropy_coded(data, pos)
            if pos < 0:
                return ContainerLayout(header, "scan data ends without a marker", None, 0)


def _jpeg_frame_header(payload: bytes) -> RasterHeader | None:
    """SOFn payload: P, Y, X, Nf (T.81 B.2.2). Y = 0 (size set by DNL) is refused."""
    if len(payload) < 6:
        return None
    precision, height, width, components = struct.unpack_from(">BHHB", payload, 0)
    if width == 0 or height == 0 or components not in (1, 3, 4):
        return None
    if len(payload) < 6 + 3 * components:
        return None
    return RasterHeader(width, height, greyscale=components == 1, bits_per_sample=precision)


def _skip_entropy_coded(data: bytes, pos: int) -> int:
    """Offset of the first real marker after entropy-coded data, or -1 at end of data.

    Inside a scan 0xFF is followed by 0x00 (byte stuffing) or RSTn; anything else
    starts a marker (T.81 B.1.1.5, F.1.2.3).
    """
    n = len(data)
    while True:
        j = data.find(b"\xff", pos)
        if j < 0 or j + 1 >= n:
            return -1
        following = data[j + 1]
        if following == 0x00 or 0xD0 <= following <= 0xD7:
            pos = j + 2
        elif following == 0xFF:
            pos = j + 1
        else:
            return j


def walk_jpeg_header(data: bytes) -> JpegHeader:
    """The JPEG header segments of :func:`jpeg_header_segments`, and where the
    first scan starts, from one walk (see :class:`JpegHeader`).

    Parameters
    ----------
    data : bytes
        The whole file, starting at SOI.

    Returns
    -------
    JpegHeader
    """
    segments: list[tuple[int, bytes]] = []
    n, pos = len(data), 2
    while pos + 2 <= n:
        if data[pos] != 0xFF:
            return JpegHeader(tuple(segments), False, None)
        marker = data[pos + 1]
        if marker == 0xFF:
            pos += 1
            continue
        if marker in _STANDALONE_MARKERS:
            pos += 2
            continue
        if marker in (_EOI, _SOI):
            break
        if marker == _SOS:
            segments.append((marker, b""))
            # A stray FF00 was read as a segment here; the container walk
            # counts it as extraneous, so it must walk from SOI itself.
            plain = all(m != 0x00 for m, _ in segments)
            return JpegHeader(tuple(segments), True, pos if plain else None)
        if pos + 4 > n:
            break
        (length,) = struct.unpack_from(">H", data, pos + 2)
        end = pos + 2 + length
        if length < 2 or end > n:
            return JpegHeader(tuple(segments), False, None)
        segments.append((marker, data[pos + 4 : end]))
        pos = end
    return JpegHeader(tuple(segments), True, None)


def jpeg_header_segments(data: bytes) -> tuple[list[tuple[int, bytes]], bool]:
    """The JPEG segments before the first scan, marker and payload (T.81 B.1.1).

    Parameters
    ----------
    data : bytes
        The whole file, starting at SOI.

    Returns
    -------
    segments : list of (int, bytes)
        ``(marker, payload)`` of each header segment in file order; the first SOS
        closes the list with an empty payload. Fill bytes and standalone markers
        (TEM, RSTn) are skipped.
    complete : bool
        False when the walk stopped at a byte that cannot start a marker or at a
        segment whose length is impossible: the segments before it are still
        returned, but the header is damaged there.
    """
    walked = walk_jpeg_header(data)
    return list(walked.segments), walked.complete


def jpeg_quantization_tables(data: bytes) -> tuple[tuple[int, ...], ...] | None:
    """The JPEG quantisation tables in force for the first scan.

    Parameters
    ----------
    data : bytes
        The whole file.

    Returns
    -------
    tuple of tuple of int, or None
        One 64-value tuple per table, in zig-zag order as stored (T.81 B.2.4.1),
        8- or 16-bit precision alike, sorted by table id (0-3). A table redefined
        before the first SOS keeps its last definition. None when the data is not
        a JPEG, holds no DQT segment, or its header (a DQT segment included) is
        malformed.
    """
    if sniff_format(data[:32]) != "jpeg":
        return None
    return quantization_tables_of(*jpeg_header_segments(data))


def quantization_tables_of(segments: list[tuple[int, bytes]], complete: bool
                           ) -> tuple[tuple[int, ...], ...] | None:
    """`jpeg_quantization_tables` from segments `jpeg_header_segments` already walked."""
    if not complete:
        return None
    tables: dict[int, tuple[int, ...]] = {}
    for marker, payload in segments:
        if marker == _DQT and not _parse_dqt(payload, tables):
            return None
    if not tables:
        return None
    return tuple(tables[table_id] for table_id in sorted(tables))


def _parse_dqt(payload: bytes, tables: dict[int, tuple[int, ...]]) -> bool:
    """Add the tables of one DQT segment (Pq/Tq byte, then 64 Qk); False if malformed."""
    pos = 0
    while pos < len(payload):
        precision, table_id = payload[pos] >> 4, payload[pos] & 0x0F
        if precision > 1 or table_id > 3:
            return False
        size = 128 if precision else 64
        values = payload[pos + 1 : pos + 1 + size]
        if len(values) != size:
            return False
        tables[table_id] = struct.unpack(">64H", values) if precision else tuple(values)
        pos += 1 + size
    return True


# --- PNG ------------------------------------------------------------------------


def _walk_png(data: bytes) -> ContainerLayout:
    """Walk PNG chunks (length, type, data, CRC) from IHDR to IEND."""
    n = len(data)
    pos = len(_PNG_SIGNATURE)
    header: RasterHeader | None = None
    while True:
        if pos + 8 > n:
            return ContainerLayout(header, "no IEND chunk", None, 0)
        length, chunk_type = struct.unpack_from(">I4s", data, pos)
        end = pos + 12 + length
        if end > n:
            return ContainerLayout(header, f"chunk {chunk_type!r} runs past the end", None, 0)
        if header is None:
            if chunk_type != b"IHDR" or length < 13:
                return ContainerLayout(None, None, "first chunk is not a valid IHDR", 0)
            width, height, bit_depth, colour_type = struct.unpack_from(">IIBB", data, pos + 8)
            if width == 0 or height == 0:
                return ContainerLayout(None, None, "IHDR states a zero size", 0)
            header = RasterHeader(width, height, colour_type in (0, 4), bit_depth)
        if chunk_type == b"IEND":
            return ContainerLayout(header, None, None, n - end)
        pos = end


# --- TIFF -----------------------------------------------------------------------

_TIFF_TYPE_SIZES = {1: 1, 3: 2, 4: 4, 16: 8}  # BYTE, SHORT, LONG, LONG8 (integer types)
_TIFF_MAX_ENTRIES = 4096
_TIFF_MAX_VALUES = 1_000_000


def _walk_tiff(data: bytes) -> ContainerLayout:
    """Read the first IFD (TIFF 6.0 section 2) and check its strips/tiles lie in the file."""
    if len(data) < 8:
        return ContainerLayout(None, "header cut off", None, 0)
    endian = "<" if data[:2] == b"II" else ">"
    (version,) = struct.unpack_from(endian + "H", data, 2)
    if version == 43:
        return ContainerLayout(None, None, "BigTIFF is not supported", 0)
    (ifd_offset,) = struct.unpack_from(endian + "I", data, 4)
    if ifd_offset + 2 > len(data):
        return ContainerLayout(None, "first IFD lies beyond the end", None, 0)
    (count,) = struct.unpack_from(endian + "H", data, ifd_offset)
    if count > _TIFF_MAX_ENTRIES:
        return ContainerLayout(None, None, f"IFD with {count} entries", 0)
    if ifd_offset + 2 + 12 * count > len(data):
        return ContainerLayout(None, "first IFD cut off", None, 0)
    tags: dict[int, tuple[int, ...]] = {}
    for i in range(count):
        entry = ifd_offset + 2 + 12 * i
        tag, values = _tiff_entry(data, endian, entry)
        if values is not None:
            tags.setdefault(tag, values)

    width = (tags.get(256) or (0,))[0]
    height = (tags.get(257) or (0,))[0]
    if width == 0 or height == 0:
        return ContainerLayout(None, None, "ImageWidth/ImageLength missing or zero", 0)
    photometric = (tags.get(262) or (-1,))[0]
    bits = max(tags.get(258) or (1,))
    header = RasterHeader(width, height, greyscale=photometric in (0, 1), bits_per_sample=bits)

    offsets, counts = tags.get(273) or tags.get(324), tags.get(279) or tags.get(325)
    if not offsets or not counts or len(offsets) != len(counts):
        reason = "strip/tile offsets and byte counts missing or unequal"
        return ContainerLayout(header, None, reason, 0)
    data_end = max(o + c for o, c in zip(offsets, counts, strict=True))
    if data_end > len(data):
        reason = f"image data ends at byte {data_end} of {len(data)}"
        return ContainerLayout(header, reason, None, 0)
    return ContainerLayout(header, None, None, 0)


def _tiff_entry(data: bytes, endian: str, entry: int) -> tuple[int, tuple[int, ...] | None]:
    """One IFD entry's integer values; None when its type is not integer or it is out of range."""
    tag, field_type, count = struct.unpack_from(endian + "HHI", data, entry)
    size = _TIFF_TYPE_SIZES.get(field_type)
    if size is None or count == 0 or count > _TIFF_MAX_VALUES:
        return tag, None
    fmt = {1: "B", 3: "H", 4: "I", 16: "Q"}[field_type]
    if size * count <= 4:
        start = entry + 8
    else:
        (start,) = struct.unpack_from(endian + "I", data, entry + 8)
    if start + size * count > len(data):
        return tag, None
    return tag, struct.unpack_from(f"{endian}{count}{fmt}", data, start)
