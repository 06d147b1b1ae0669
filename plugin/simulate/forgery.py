"""Forged EXIF claims for validation: a genuine photo whose Make/Model are
rewritten in place to name another camera.

The careful forger's edit: the Make and Model strings are overwritten byte for
byte inside the existing EXIF (NUL-padded, same counts), so every other byte and
the whole EXIF structure stay as the camera wrote them (exiftool keeps structure
likewise).  A tool that re-serialises the EXIF (``plugin.demo.forge_exif``, piexif)
also leaves its own layout; this one leaves only the claim to contradict.
"""

from __future__ import annotations

import struct
from pathlib import Path

_MAKE, _MODEL = 0x010F, 0x0110


def forge_in_place(source: Path, target: Path, make: str, model: str) -> bool:
    """Copy `source` to `target` with IFD0 Make/Model overwritten in place.

    Returns False (and writes nothing) when the file has no such strings or a
    claimed string does not fit their space.
    """
    data = bytearray(source.read_bytes())
    try:
        places = _string_places(data)
    except struct.error:  # a damaged EXIF block: nothing to forge
        return False
    wanted = {_MAKE: make.encode("ascii"), _MODEL: model.encode("ascii")}
    if places is None or set(places) != set(wanted):
        return False
    for tag, text in wanted.items():
        offset, n = places[tag]
        if len(text) + 1 > n or offset + n > len(data):
            return False
    for tag, text in wanted.items():
        offset, n = places[tag]
        data[offset:offset + n] = text + b"\x00" * (n - len(text))
    target.write_bytes(bytes(data))
    return True


def _string_places(data: bytearray) -> dict[int, tuple[int, int]] | None:
    """File offset and byte count of the IFD0 Make and Model strings."""
    start = data.find(b"Exif\x00\x00")
    if start < 0:
        return None
    base = start + 6
    endian = "<" if data[base:base + 2] == b"II" else ">"
    (ifd,) = struct.unpack_from(endian + "I", data, base + 4)
    (count,) = struct.unpack_from(endian + "H", data, base + ifd)
    places = {}
    for i in range(count):
        at = base + ifd + 2 + 12 * i
        tag, kind, n, value = struct.unpack_from(endian + "HHII", data, at)
        if tag in (_MAKE, _MODEL) and kind == 2:
            places[tag] = (base + value if n > 4 else at + 8, n)
    return places
