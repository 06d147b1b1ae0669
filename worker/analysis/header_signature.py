"""The JPEG header signature of a file: how the camera's firmware wrote the file.

Kee, Johnson & Farid 2011 ("Digital image authentication from JPEG headers",
IEEE TIFS 6(3), doi:10.1109/TIFS.2011.2128309) show that the encoding choices a
camera makes (quantisation and Huffman tables, the thumbnail's size and tables,
the EXIF directory layout) identify the make and model far better than the
camera name the file claims, and are untouched by the scene.  This module reads
those choices from the bytes, as named *components*, each a short string, so the
registry can learn per camera which components are stable and compare a photo
with what the claimed or predicted camera wrote at enrollment.

Components (absent ones are simply not in the dict):

- ``markers``: the segment markers before the first scan, in file order
  (``APP0,APP1,DQT,SOF0,DHT,SOS``; repeats kept);
- ``frame``: frame type, precision and per-component sampling factors;
- ``quantization``: digest of the quantisation tables (T.81 B.2.4.1);
- ``huffman``: digest of the Huffman tables (T.81 B.2.4.2), by class and id;
- ``thumbnail``: size and quantisation digest of the EXIF thumbnail, or ``none``;
- ``exif_layout``: byte order and entry count of each EXIF directory (IFD0,
  Exif, Interop, IFD1), the counts of Kee et al.;
- ``exif_order``: digest of the tag order of those directories;
- ``maker_note``: presence and format (its leading signature) of the maker note;
- ``gps``: whether a GPS directory is present (kept apart and out of the
  directory counts: it follows the user's setting, not the camera model).

Parsing never raises on malformed bytes: a part that cannot be read is left
out, or the whole signature is None when the file is not a JPEG.
"""

from __future__ import annotations

import hashlib
import struct

from lensprint.worker.analysis.container_layout import (
    JPEG_FRAME_MARKERS,
    JpegHeader,
    quantization_tables_of,
    sniff_format,
    walk_container,
    walk_jpeg_header,
)

_SOS, _EOI, _SOI, _DHT, _DQT, _APP1 = 0xDA, 0xD9, 0xD8, 0xC4, 0xDB, 0xE1
_MARKER_NAMES = {
    **{0xE0 + i: f"APP{i}" for i in range(16)},
    **{0xC0 + i: f"SOF{i}" for i in range(16) if i not in (4, 8, 12)},
    _DHT: "DHT", _DQT: "DQT", _SOS: "SOS", 0xDD: "DRI", 0xFE: "COM", 0xCC: "DAC",
}
_EXIF_POINTER, _GPS_POINTER, _INTEROP_POINTER, _MAKER_NOTE = 0x8769, 0x8825, 0xA005, 0x927C
_THUMBNAIL_OFFSET, _THUMBNAIL_LENGTH = 0x0201, 0x0202
_MAX_ENTRIES = 1024  # larger counts mean a corrupt directory, not a camera's layout
_MAKER_NOTE_LABEL_BYTES = 10

HEADER_COMPONENTS = ("markers", "frame", "quantization", "huffman", "thumbnail",
                     "exif_layout", "exif_order", "maker_note", "gps")
"""Every component name `header_signature` may return, in report order."""


def _digest(parts: bytes) -> str:
    return hashlib.sha256(parts).hexdigest()[:16]


def _frame(payload: bytes, marker: int) -> str | None:
    if len(payload) < 6:
        return None
    precision, _, _, components = struct.unpack_from(">BHHB", payload, 0)
    if len(payload) < 6 + 3 * components:
        return None
    sampling = ",".join(f"{payload[7 + 3 * i] >> 4}x{payload[7 + 3 * i] & 15}"
                        for i in range(components))
    return f"{_MARKER_NAMES.get(marker, hex(marker))} {precision}bit {sampling}"


def _huffman(payloads: list[bytes]) -> str | None:
    """Digest of the Huffman tables by (class, id), last definition winning."""
    tables: dict[int, bytes] = {}
    for payload in payloads:
        pos = 0
        while pos + 17 <= len(payload):
            key = payload[pos]
            count = sum(payload[pos + 1:pos + 17])
            end = pos + 17 + count
            if end > len(payload):
                return None
            tables[key] = payload[pos:end]
            pos = end
    if not tables:
        return None
    return _digest(b"".join(tables[k] for k in sorted(tables)))


class _Tiff:
    """Bounds-checked reads inside one EXIF TIFF block."""

    def __init__(self, block: bytes):
        self.block = block
        self.endian = "<" if block[:2] == b"II" else ">"

    def u16(self, pos: int) -> int | None:
        if pos < 0 or pos + 2 > len(self.block):
            return None
        return struct.unpack_from(self.endian + "H", self.block, pos)[0]

    def u32(self, pos: int) -> int | None:
        if pos < 0 or pos + 4 > len(self.block):
            return None
        return struct.unpack_from(self.endian + "I", self.block, pos)[0]

    def directory(self, offset: int | None
                  ) -> tuple[list[tuple[int, int, int, int]], int | None] | None:
        """Entries (tag, type, count, value or offset) and the next-IFD offset;
        None when the directory lies outside the block or is implausibly long."""
        if offset is None:
            return None
        count = self.u16(offset)
        if count is None or count > _MAX_ENTRIES or offset + 2 + 12 * count > len(self.block):
            return None
        entries = []
        for i in range(count):
            at = offset + 2 + 12 * i
            tag, kind = self.u16(at), self.u16(at + 2)
            entries.append((tag, kind, self.u32(at + 4), self.u32(at + 8)))
        return entries, self.u32(offset + 2 + 12 * count)


def _maker_note_label(block: bytes, offset: int | None, count: int | None) -> str:
    if offset is None or count is None or count < 4:
        return "present:short"
    head = block[offset:offset + min(count, _MAKER_NOTE_LABEL_BYTES)]
    if len(head) < 4:
        return "present:outside"
    label = []
    for byte in head:
        if 0x20 <= byte < 0x7F:
            label.append(chr(byte))
        else:
            break
    if len(label) >= 3:
        return "present:" + "".join(label).strip()
    # Canon, and others, write a bare TIFF directory without a signature.
    bare_ifd = head[:2] != b"\x00\x00" or head[2:4] != b"\x00\x00"
    return "present:ifd" if bare_ifd else "present:binary"


def _exif_components(app1: bytes) -> dict[str, str]:
    """The EXIF-structure components of one APP1 Exif payload."""
    if not app1.startswith(b"Exif\x00\x00") or len(app1) < 14:
        return {}
    block = app1[6:]
    if block[:2] not in (b"II", b"MM"):
        return {}
    tiff = _Tiff(block)
    first = tiff.u32(4)
    ifd0 = tiff.directory(first) if first is not None else None
    if ifd0 is None:
        return {}
    layout, order = [block[:2].decode()], []
    directories = [("IFD0", ifd0[0])]
    pointers = {tag: value for tag, _, _, value in ifd0[0]}
    maker = "none"
    thumbnail = "none"
    gps = "yes" if _GPS_POINTER in pointers else "no"
    if _EXIF_POINTER in pointers:
        exif_dir = tiff.directory(pointers[_EXIF_POINTER])
        if exif_dir is not None:
            directories.append(("Exif", exif_dir[0]))
            exif_pointers = {tag: (count, value) for tag, _, count, value in exif_dir[0]}
            if _MAKER_NOTE in exif_pointers:
                count, value = exif_pointers[_MAKER_NOTE]
                maker = _maker_note_label(block, value, count)
            if _INTEROP_POINTER in exif_pointers:
                interop = tiff.directory(exif_pointers[_INTEROP_POINTER][1])
                if interop is not None:
                    directories.append(("Interop", interop[0]))
    if ifd0[1]:
        ifd1 = tiff.directory(ifd0[1])
        if ifd1 is not None:
            directories.append(("IFD1", ifd1[0]))
            thumbnail = _thumbnail(block, {tag: value for tag, _, _, value in ifd1[0]})
    for name, entries in directories:
        tags = [tag for tag, *_ in entries if tag != _GPS_POINTER]
        layout.append(f"{name}:{len(tags)}")
        order.append(name.encode() + b"".join(struct.pack(">H", t) for t in tags))
    return {"exif_layout": " ".join(layout), "exif_order": _digest(b"|".join(order)),
            "maker_note": maker, "thumbnail": thumbnail, "gps": gps}


def _thumbnail(block: bytes, ifd1: dict[int, int]) -> str:
    offset, length = ifd1.get(_THUMBNAIL_OFFSET), ifd1.get(_THUMBNAIL_LENGTH)
    if offset is None or length is None:
        return "none"
    if offset + length > len(block):
        return "unreadable"
    blob = block[offset:offset + length]
    if sniff_format(blob[:32]) != "jpeg":
        return "unreadable"
    # One walk of the thumbnail's header serves its size and its tables.
    walked = walk_jpeg_header(blob)
    size = walk_container(blob, "jpeg", walked).header
    tables = quantization_tables_of(walked.segments, walked.complete)
    size_text = f"{size.width}x{size.height}" if size else "?"
    table_text = _digest(repr(tables).encode()) if tables else "?"
    return f"{size_text} q:{table_text}"


def header_signature(data: bytes, jpeg_header: JpegHeader | None = None
                     ) -> dict[str, str] | None:
    """The header signature components of a file's bytes.

    Parameters
    ----------
    data : bytes
        The whole file (read-only evidence bytes).
    jpeg_header : JpegHeader, optional
        :func:`~lensprint.worker.analysis.container_layout.walk_jpeg_header` of
        these same bytes when the caller has walked them already (the analysis
        has: :attr:`~lensprint.worker.analysis.image_analysis.ImageAnalysis.jpeg_header`);
        otherwise they are walked here.

    Returns
    -------
    dict of str to str, or None
        Component name (see `HEADER_COMPONENTS`) to value; None when the file is
        not a JPEG.
    """
    if sniff_format(data[:32]) != "jpeg":
        return None
    walked = jpeg_header if jpeg_header is not None else walk_jpeg_header(data)
    segments, complete = walked.segments, walked.complete
    signature: dict[str, str] = {
        "markers": ",".join(_MARKER_NAMES.get(m, f"0x{m:02X}") for m, _ in segments)}
    for marker, payload in segments:
        if marker in JPEG_FRAME_MARKERS:
            frame = _frame(payload, marker)
            if frame is not None:
                signature["frame"] = frame
            break
    tables = quantization_tables_of(segments, complete)
    if tables is not None:
        signature["quantization"] = _digest(repr(tables).encode())
    huffman = _huffman([p for m, p in segments if m == _DHT])
    if huffman is not None:
        signature["huffman"] = huffman
    signature["thumbnail"] = "none"
    signature["maker_note"] = "none"
    for marker, payload in segments:
        if marker == _APP1 and payload.startswith(b"Exif\x00\x00"):
            signature.update(_exif_components(payload))
            break
    return signature
