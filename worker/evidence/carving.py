"""Carving JPEGs out of a file system's space that no file (live or deleted) claims.

Header/footer carving refined by structure (as PhotoRec does, and as Garfinkel,
"Carving contiguous and fragmented files with fast object validation", DFRWS 2007,
validates): a candidate starts at a block boundary with SOI + a marker (FF D8 FF),
lies in no block of a file the walk found, and runs through its markers and scans
to EOI (`container_layout.walk_container`); an incomplete or damaged structure is
no carved file. Only contiguous JPEGs are recovered (no fragment reassembly).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

from lensprint.worker.analysis.container_layout import walk_container
from lensprint.worker.evidence.sources import ByteSource

CARVED_FOLDER = "$carved"
_SIGNATURE = b"\xff\xd8\xff"
_WINDOW_BYTES = 4 << 20
_FIRST_READ = 1 << 20
MAX_CARVED_BYTES = 64 << 20


def jpeg_length(source: ByteSource, offset: int, limit: int = MAX_CARVED_BYTES) -> int | None:
    """Bytes of the complete JPEG starting at ``offset``, or None if there is none."""
    want = _FIRST_READ
    while True:
        data = source.read_at(offset, min(want, limit, source.size - offset))
        if not data.startswith(_SIGNATURE):
            return None
        layout = walk_container(data, "jpeg")
        if layout.header is not None and layout.truncated_reason is None and \
                layout.corrupt_reason is None:
            return len(data) - layout.trailing_bytes
        if layout.truncated_reason is None or len(data) >= min(limit, source.size - offset):
            return None  # damaged, or still cut at the limit / end of the volume
        want *= 4


def carve_jpegs(source: ByteSource, block_size: int,
                claimed: Callable[[int], bool]) -> Iterator[tuple[int, int]]:
    """(offset, length) of each complete JPEG in unclaimed blocks of ``source``.

    Parameters
    ----------
    source : ByteSource
        The file system's bytes (its partition).
    block_size : int
        Its block (cluster or sector) size: files start at block boundaries.
    claimed : callable
        True for a block number some walked file occupies.
    """
    offset, resume = 0, 0
    while offset < source.size:
        window = source.read_at(offset, _WINDOW_BYTES + len(_SIGNATURE) - 1)
        position = window.find(_SIGNATURE)
        while 0 <= position < _WINDOW_BYTES:
            at = offset + position
            if at >= resume and at % block_size == 0 and not claimed(at // block_size):
                length = jpeg_length(source, at)
                if length:
                    yield at, length
                    resume = at + length  # its thumbnails are part of it
            position = window.find(_SIGNATURE, position + 1)
        offset += _WINDOW_BYTES
