"""EWF-E01 media chunks located from the section chain and inflated with libdeflate.

The libewf-python wheel is built without zlib, so libewf inflates with its own
fallback decoder: about 5-15 MB/s on photo data, where libdeflate (E. Biggers,
through the ``deflate`` package) inflates the same chunks at hundreds of MB/s,
about 1.6x CPython's zlib (bench/ingest.py --containers). libewf stays the
reference: it opens and checks the set, gives the metadata and hashes, and reads
every chunk this reader cannot vouch for.

Layout (libewf's documentation, J. Metz, "Expert Witness Compression Format
(EWF)", §2–§3): each segment file is a 13-byte file header and a chain of
sections, each a 76-byte descriptor (type, next offset, size, Adler-32). The
``volume`` (or ``disk``) section gives chunk count, sectors per chunk and bytes
per sector; each ``table`` section lists 32-bit chunk offsets (relative to the
table's 64-bit base offset; the most significant bit marks a zlib-compressed
chunk). A chunk ends where the next one starts, the table's last one where its
``sectors`` section (or, in EnCase 1 and SMART files, the table section) ends.
An uncompressed chunk carries an Adler-32 of its data; a compressed one is a
zlib stream, whose own Adler-32 libdeflate checks.

Every chunk is checked (its checksum and its inflated size); one that fails, or
a table whose entries fail their Adler-32, is handed to libewf, so the bytes
returned are libewf's whenever the two could differ. libewf reads a chunk that
fails its checksum as zeros without an error, so such chunks are also kept in
``failed_checksums`` for the walk to report.
"""

from __future__ import annotations

import os
import struct
import sys
import threading
from array import array
from bisect import bisect_right
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import deflate

from lensprint.worker.evidence_io import open_read_only

_SIGNATURE = b"EVF\x09\x0d\x0a\xff\x00"
_FILE_HEADER = 13
_DESCRIPTOR = struct.Struct("<16sQQ40xI")  # type, next, size, (padding), Adler-32
_TABLE_HEADER = struct.Struct("<I4xQ4xI")  # entries, base offset, Adler-32
_MAX_SECTIONS = 1 << 20  # per segment: a chain longer than this is a loop
_CACHED_TABLES = 8  # entry arrays kept (≤ 256 KiB each), so memory stays flat
_COMPRESSED = 1 << 31
_RUN_BYTES = 4 << 20  # the most stored bytes one pread takes

# (media bytes or None, the stored bytes failed a checksum); libdeflate gives a
# bytearray, a stored chunk is a view of the bytes read from its segment.
Chunk = tuple[bytearray | memoryview | None, bool]


class UnsupportedLayoutError(Exception):
    """The set is not one this reader locates chunks in (libewf reads all of it)."""


@dataclass(frozen=True)
class _Table:
    segment: int  # index into the segment files
    first_chunk: int  # media chunk number of its first entry
    count: int
    entries_at: int  # file offset of the entry array
    base: int  # what entry offsets are relative to
    data_end: int  # where the table's last chunk ends


def _adler(data: bytes) -> int:
    return deflate.adler32(data) & 0xFFFFFFFF


class EwfChunks:
    """Chunk locations of an EWF-E01 set; ``chunk(i)`` is chunk i's bytes or None.

    Parameters
    ----------
    paths : sequence of str
        The segment files in order (``.E01``, ``.E02`` …), as libewf globbed them.
    media_size : int
        libewf's media size; a volume section that disagrees is not trusted.

    Raises
    ------
    UnsupportedLayoutError
        EWF2 (``.Ex01``), logical (``.L01``) or a chain this reader does not follow.
    OSError
        A segment cannot be opened read-only.
    """

    def __init__(self, paths: Sequence[str], media_size: int) -> None:
        self._fds: list[int] = []
        self._entries: OrderedDict[int, array | None] = OrderedDict()
        # The table cache is shared with the read-ahead thread (read_ahead.py).
        self._entries_lock = threading.Lock()
        try:
            for path in paths:
                self._fds.append(open_read_only(Path(path)))
            self.chunk_size, chunk_count = self._locate(media_size)
        except BaseException:
            self.close()
            raise
        self._last_size = media_size - (chunk_count - 1) * self.chunk_size
        self.chunk_count = chunk_count
        # Chunks whose stored bytes failed their checksum (libewf then reads them,
        # as zeros and without an error): the walk reports them.
        self.failed_checksums: set[int] = set()

    def _locate(self, media_size: int) -> tuple[int, int]:
        volume: tuple[int, int, int] | None = None
        self._tables: list[_Table] = []
        for segment, fd in enumerate(self._fds):
            head = os.pread(fd, _FILE_HEADER, 0)
            if len(head) < _FILE_HEADER or head[:8] != _SIGNATURE or \
                    struct.unpack_from("<H", head, 9)[0] != segment + 1:
                raise UnsupportedLayoutError(
                    f"segment {segment + 1}: not an EWF-E01 segment header")
            volume = self._sections(segment, fd, volume)
        if volume is None:
            raise UnsupportedLayoutError("no volume section")
        chunk_count, chunk_size, sectors_bytes = volume
        located = sum(t.count for t in self._tables)
        if chunk_size <= 0 or located != chunk_count or sectors_bytes != media_size or \
                not (chunk_count - 1) * chunk_size < media_size <= chunk_count * chunk_size:
            raise UnsupportedLayoutError(f"{located} chunks in tables, {chunk_count} in the volume "
                                    f"section of {sectors_bytes} bytes (libewf: {media_size})")
        self._starts = [t.first_chunk for t in self._tables]
        return chunk_size, chunk_count

    def _sections(self, segment: int, fd: int,
                  volume: tuple[int, int, int] | None) -> tuple[int, int, int] | None:
        offset, sectors_end = _FILE_HEADER, None
        for _ in range(_MAX_SECTIONS):
            raw = os.pread(fd, _DESCRIPTOR.size, offset)
            if len(raw) < _DESCRIPTOR.size:
                raise UnsupportedLayoutError(
                    f"segment {segment + 1} ends inside a section descriptor")
            kind, following, size, checksum = _DESCRIPTOR.unpack(raw)
            if _adler(raw[:72]) != checksum:
                raise UnsupportedLayoutError(
                    f"segment {segment + 1}: section descriptor at {offset} fails its Adler-32")
            kind, data_at = kind.rstrip(b"\0"), offset + _DESCRIPTOR.size
            if kind in (b"volume", b"disk") and volume is None:
                volume = _volume(os.pread(fd, min(size - _DESCRIPTOR.size, 1052), data_at))
            elif kind == b"sectors":
                sectors_end = offset + size
            elif kind == b"table":
                self._table(segment, fd, data_at, sectors_end or offset + size)
            if kind in (b"next", b"done") or following <= offset:
                return volume
            offset = following
        raise UnsupportedLayoutError(f"segment {segment + 1}: section chain does not end")

    def _table(self, segment: int, fd: int, data_at: int, data_end: int) -> None:
        raw = os.pread(fd, _TABLE_HEADER.size, data_at)
        if len(raw) < _TABLE_HEADER.size:
            raise UnsupportedLayoutError(f"segment {segment + 1}: table header cut short")
        count, base, checksum = _TABLE_HEADER.unpack(raw)
        if _adler(raw[:20]) != checksum:
            raise UnsupportedLayoutError(f"segment {segment + 1}: table header fails its Adler-32")
        first = self._tables[-1].first_chunk + self._tables[-1].count if self._tables else 0
        self._tables.append(_Table(segment, first, count, data_at + _TABLE_HEADER.size, base,
                                   data_end))

    def _table_entries(self, index: int) -> array | None:
        with self._entries_lock:
            return self._cached_table_entries(index)

    def _cached_table_entries(self, index: int) -> array | None:
        if index in self._entries:
            self._entries.move_to_end(index)
            return self._entries[index]
        table = self._tables[index]
        raw = os.pread(self._fds[table.segment], 4 * table.count + 4, table.entries_at)
        entries: array | None = None
        # The footer checksum guards the offsets; a failed one leaves the table
        # to libewf, which falls back on the table2 mirror.
        if len(raw) == 4 * table.count + 4 and \
                _adler(raw[:-4]) == struct.unpack_from("<I", raw, len(raw) - 4)[0]:
            entries = array("I")  # 4 bytes on every platform CPython builds for
            entries.frombytes(raw[:-4])
            if sys.byteorder == "big":
                entries.byteswap()
        self._entries[index] = entries
        while len(self._entries) > _CACHED_TABLES:
            self._entries.popitem(last=False)
        return entries

    def expected_size(self, chunk: int) -> int:
        """Bytes chunk ``chunk`` holds (the media's last chunk may be short)."""
        return self._last_size if chunk == self.chunk_count - 1 else self.chunk_size

    def stored_span(self, index: int) -> tuple[int, int, int, bool] | None:
        """Where chunk ``index`` is stored: (segment index, start, end, compressed),
        or None when its table fails its checksum or the span is implausible."""
        return self._spans(index, index)[0]

    def _spans(self, first: int, last: int) -> list[tuple[int, int, int, bool] | None]:
        """:meth:`stored_span` of chunks ``first`` … ``last``, one table look-up per table."""
        spans: list[tuple[int, int, int, bool] | None] = []
        index = first
        while index <= last:
            table_index = bisect_right(self._starts, index) - 1
            table = self._tables[table_index]
            stop = min(last, table.first_chunk + table.count - 1)
            entries = self._table_entries(table_index)
            if entries is None:
                spans += [None] * (stop - index + 1)
            else:
                spans += [self._span(table, entries, position) for position in
                          range(index - table.first_chunk, stop - table.first_chunk + 1)]
            index = stop + 1
        return spans

    def _span(self, table: _Table, entries: array,
              position: int) -> tuple[int, int, int, bool] | None:
        entry = entries[position]
        start = table.base + (entry & ~_COMPRESSED)
        end = table.base + (entries[position + 1] & ~_COMPRESSED) \
            if position + 1 < table.count else table.data_end
        if not 0 < end - start <= 2 * self.chunk_size + 64:
            return None  # e.g. EnCase 6.7.1's overflowed 31-bit offsets
        return table.segment, start, end, bool(entry & _COMPRESSED)

    def chunk(self, index: int) -> bytes | None:
        """Chunk ``index``'s media bytes, or None when its stored form fails a check
        (a failed checksum is kept in ``failed_checksums``)."""
        (data, failed), = self.read_chunks(index, index)
        if failed:
            self.failed_checksums.add(index)
        return None if data is None else bytes(data)

    def read_chunks(self, first: int, last: int) -> list[Chunk]:
        """(media bytes or None, whether the stored bytes failed their checksum) of
        chunks ``first`` … ``last``. Records nothing, so any thread may call it.

        A chunk ends where the next begins, so the chunks of a read lie one after
        another in their segment: they are read with one ``pread`` per run (not one
        per chunk) and decoded from views of it. None means libewf is to read the
        chunk: its table fails its checksum, its span is implausible, its stored
        bytes fail a check, or the segment read failed (libewf then says why).
        """
        found: list[Chunk] = []
        run: list[tuple[int, int, int, bool]] = []  # (chunk, start, end, compressed)
        segment = -1
        for index, span in enumerate(self._spans(first, last), first):
            if run and (span is None or span[0] != segment or span[1] != run[-1][2]
                        or span[2] - run[0][1] > _RUN_BYTES):
                found += self._decode_run(segment, run)
                run = []
            if span is None:
                found.append((None, False))
            else:
                segment = span[0]
                run.append((index, span[1], span[2], span[3]))
        if run:
            found += self._decode_run(segment, run)
        return found

    def _decode_run(self, segment: int, run: list[tuple[int, int, int, bool]]) -> list[Chunk]:
        base = run[0][1]
        try:
            stored = memoryview(os.pread(self._fds[segment], run[-1][2] - base, base))
        except OSError:
            return [(None, False)] * len(run)
        return [self._decode(stored[start - base:end - base], compressed,
                             self.expected_size(index))
                for index, start, end, compressed in run]

    @staticmethod
    def _decode(stored: memoryview, compressed: bool, want: int) -> Chunk:
        if compressed:
            try:  # checks the stream's Adler-32; trailing bytes are ignored
                data = deflate.zlib_decompress(stored, want)
            except deflate.DeflateError:
                return None, True
            return (data if len(data) == want else None), False
        if len(stored) < want + 4:
            return None, False  # cut short (a truncated segment)
        data = stored[:want]
        if _adler(data) != int.from_bytes(stored[want:want + 4], "little"):
            return None, True
        return data, False  # a view of the run read: copied once, by whoever keeps it

    def close(self) -> None:
        for fd in self._fds:
            os.close(fd)
        self._fds.clear()


def _volume(data: bytes) -> tuple[int, int, int]:
    """(chunk count, chunk bytes, media bytes) of a volume section's data.

    The EnCase/FTK form is 1052 bytes with a 64-bit sector count at 16; the
    original specification's 94-byte form (SMART) has a 32-bit one.
    """
    if len(data) < 24:
        raise UnsupportedLayoutError("volume section cut short")
    chunks, sectors_per_chunk, bytes_per_sector = struct.unpack_from("<III", data, 4)
    sectors = struct.unpack_from("<Q" if len(data) >= 1052 else "<I", data, 16)[0]
    return chunks, sectors_per_chunk * bytes_per_sector, sectors * bytes_per_sector
