"""Random-access byte sources: a host file, split raw segments, an EWF set, a member.

Every layer of a container (disk image, partition, file inside, archive member)
is read through one small interface, ``size`` and ``read_at(offset, n)``, so that
nesting (a ZIP inside a FAT partition inside an E01) needs no special case.
"""

from __future__ import annotations

import io
import mmap
import os
import re
from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

from lensprint.worker.evidence.ewf_chunks import EwfChunks, UnsupportedLayoutError
from lensprint.worker.evidence.libewf_errors import ChecksumErrors
from lensprint.worker.evidence.read_ahead import ChunkReadAhead
from lensprint.worker.evidence_io import open_read_only


class ByteSource(Protocol):
    """What every layer offers: its size and positioned reads."""

    size: int

    def read_at(self, offset: int, length: int) -> bytes:
        """Up to ``length`` bytes at ``offset`` (fewer only at the end)."""


def read_buffer(size: int) -> memoryview:
    """A writable buffer of ``size`` bytes for :func:`read_into`, page-aligned.

    The kernel copies a read into a destination that is not 64-byte aligned about
    four times slower (measured here: 108 MB read in 46 ms into a bytearray, whose
    data sits at 16 mod 64, against 12 ms into a page-aligned buffer), and a
    bytearray's data is not: an anonymous mapping is.
    """
    return memoryview(mmap.mmap(-1, size))


def read_into(source: ByteSource, offset: int, buffer: memoryview) -> int:
    """Fill ``buffer`` with the bytes of ``source`` at ``offset``; the count read
    (fewer only at the end).

    A layer that offers ``read_into`` itself copies each byte once, into the
    caller's buffer (which the caller reuses, file after file); others are read
    with ``read_at`` and copied.
    """
    method = getattr(source, "read_into", None)
    if method is not None:
        return method(offset, buffer)
    data = source.read_at(offset, len(buffer))
    buffer[:len(data)] = data
    return len(data)


def corrupt_chunks_under(source: ByteSource, start: int = 0, end: int | None = None) -> list[int]:
    """Media offsets of the EWF chunks that failed their checksum under bytes
    [start, end) of ``source``, as far as they have been read.

    libewf reads such a chunk as zeros without an error; a layer that knows where
    its bytes come from offers ``corrupt_between(start, end)`` (a partition, a
    file's data runs, an archive member), a layer without checksums does not.
    """
    end = source.size if end is None else min(end, source.size)
    probe = getattr(source, "corrupt_between", None)
    return probe(start, end) if probe is not None and end > start else []


def prefetch(source: ByteSource, start: int = 0, end: int | None = None) -> None:
    """Announce that bytes [start, end) of ``source`` will be read next.

    An EWF set read with read-ahead starts inflating the chunks under them on its
    worker thread; a layer that knows where its bytes lie passes the announcement
    down (``prefetch_between``); anything else ignores it.
    """
    end = source.size if end is None else min(end, source.size)
    probe = getattr(source, "prefetch_between", None)
    if probe is not None and end > start:
        probe(start, end)


class HostFiles:
    """One file, or split raw segments read as one stream, opened read-only.

    ``os.pread`` never moves a shared file position, so one object can serve
    TSK's callbacks and a hash stream alike.
    """

    def __init__(self, paths: Sequence[str | os.PathLike[str]]) -> None:
        self.paths = [os.fspath(p) for p in paths]
        self._fds: list[int] = []
        self._starts: list[int] = []
        total = 0
        try:
            for path in self.paths:
                fd = open_read_only(Path(path))
                self._fds.append(fd)
                self._starts.append(total)
                total += os.fstat(fd).st_size
        except OSError:
            self.close()
            raise
        self.size = total

    def read_at(self, offset: int, length: int) -> bytes:
        chunks = []
        end = min(offset + max(length, 0), self.size)
        while offset < end:
            index = _segment_of(self._starts, offset)
            segment_end = (self._starts[index + 1] if index + 1 < len(self._starts)
                           else self.size)
            want = min(end, segment_end) - offset
            chunk = os.pread(self._fds[index], want, offset - self._starts[index])
            if not chunk:
                break
            chunks.append(chunk)
            offset += len(chunk)
        return b"".join(chunks)

    def read_into(self, offset: int, buffer: memoryview) -> int:
        done, end = 0, min(offset + len(buffer), self.size)
        while offset < end:
            index = _segment_of(self._starts, offset)
            segment_end = (self._starts[index + 1] if index + 1 < len(self._starts)
                           else self.size)
            want = min(end, segment_end) - offset
            count = os.preadv(self._fds[index], [buffer[done:done + want]],
                              offset - self._starts[index])
            if not count:
                break
            done += count
            offset += count
        return done

    def close(self) -> None:
        for fd in self._fds:
            os.close(fd)
        self._fds.clear()


def _segment_of(starts: list[int], offset: int) -> int:
    low, high = 0, len(starts) - 1
    while low < high:  # the last segment starting at or before offset
        middle = (low + high + 1) // 2
        if starts[middle] <= offset:
            low = middle
        else:
            high = middle - 1
    return low


_SPLIT_RAW = re.compile(r"^(?P<stem>.*\.)(?P<number>0+[01])$")


def split_raw_segments(path: str) -> list[str]:
    """``path`` and its following split-raw segments (``x.000``/``x.001``, ``x.002`` …).

    A name not ending in a first segment number is a single file.
    """
    match = _SPLIT_RAW.match(path)
    if not match:
        return [path]
    stem, number = match["stem"], match["number"]
    width, index = len(number), int(number)
    segments = []
    while os.path.isfile(candidate := f"{stem}{index:0{width}d}"):
        segments.append(candidate)
        index += 1
    return segments or [path]


_LONG_READ = 256 << 10  # hashing, verification: read straight, not through the cache
_CACHED_BYTES = 8 << 20  # chunks kept for short reads, per open EWF set


class EwfIncompleteError(OSError):
    """An EWF set whose media cannot be read to its end (a segment missing or cut)."""


class EwfMedia:
    """The media stream of an EWF set (``.E01``, ``.E02`` …) through libewf, read-only.

    ``read_ahead`` inflates the chunks that follow each read on a worker thread
    (:class:`ChunkReadAhead`): for a reader that walks the whole image, as the
    ingest walk and the verification do, not for one that reads a single file.
    """

    def __init__(self, segments: Sequence[str], *, read_ahead: bool = False) -> None:
        import pyewf

        self.paths = list(segments)
        self.handle = pyewf.handle()
        try:
            self.handle.open(self.paths, "r")
        except (OSError, RuntimeError) as exc:
            raise OSError(str(exc)) from None
        self.size = self.handle.get_media_size()
        self._chunk_size = self.handle.get_chunk_size()
        self._chunks = _chunk_reader(self.paths, self.size, self._chunk_size)
        # Which reader inflates the media (the bench reports it).
        self.inflater = "libdeflate" if self._chunks is not None else "libewf"
        self.read_ahead = ChunkReadAhead(self._chunks) \
            if read_ahead and self._chunks is not None else None
        # libewf's own checksum-error list: the chunks it read alone (EWF2, tables
        # failing their checksum, layouts the chunk reader does not place) and read
        # as zeros are known from it. None where this pyewf build does not give it.
        self._libewf_failed: set[int] = set()
        try:
            self._libewf_errors: ChecksumErrors | None = ChecksumErrors(
                self.handle, pyewf.__file__, pyewf.get_version())
        except OSError:
            self._libewf_errors = None
        # Reads libewf served alone while its checksum errors were not readable.
        self.unchecked_reads = 0
        self._cached: OrderedDict[int, bytes | bytearray] = OrderedDict()  # chunk -> bytes
        self._cache_chunks = max(8, _CACHED_BYTES // self._chunk_size)
        # The media's last sector lies in the last segment: a missing or truncated
        # segment shows here, not somewhere in the middle of a walk.
        try:
            self.read_at(max(0, self.size - 512), 512)
        except OSError as exc:
            self.close()
            raise EwfIncompleteError(f"the media cannot be read to its end (a segment missing or "
                                     f"truncated?): {_first_line(exc)}") from None

    def read_at(self, offset: int, length: int) -> bytes:
        length = max(0, min(length, self.size - offset))
        if not length:
            return b""
        size = self._chunk_size
        first, last = offset // size, (offset + length - 1) // size
        if length >= _LONG_READ and self._chunks is None:
            return self._libewf_read(offset, length)  # libewf's one call, not one per chunk
        # TSK asks for one sector, cluster or table at a time, and each reads into a
        # whole chunk: short reads are served from the chunks last read.
        parts = self._chunk_parts(first, last) if length >= _LONG_READ else \
            self._cached_chunks(first, last)
        # The end chunks trimmed as views: one copy of the span, into immutable bytes
        # (libdeflate gives bytearrays).
        end = offset + length - last * size
        start = offset - first * size
        if len(parts) == 1:
            only = parts[0]
            if type(only) is bytes and start == 0 and end == len(only):
                return only
            return bytes(memoryview(only)[start:end])
        if end < len(parts[-1]):
            parts[-1] = memoryview(parts[-1])[:end]
        if start:
            parts[0] = memoryview(parts[0])[start:]
        return b"".join(parts)

    def read_into(self, offset: int, buffer: memoryview) -> int:
        """:func:`read_into` for the media: a long read copies each chunk once, into
        ``buffer``, with no joined copy of the span."""
        length = max(0, min(len(buffer), self.size - offset))
        if length < _LONG_READ or self._chunks is None:
            data = self.read_at(offset, length)
            buffer[:len(data)] = data
            return len(data)
        size = self._chunk_size
        first, last = offset // size, (offset + length - 1) // size
        skip, done = offset - first * size, 0
        for part in self._chunk_parts(first, last):
            piece = memoryview(part)[skip:skip + length - done]
            buffer[done:done + len(piece)] = piece
            done += len(piece)
            skip = 0
        return done

    def _cached_chunks(self, first: int, last: int) -> list[bytes | bytearray]:
        cached = self._cached
        missing = [index for index in range(first, last + 1) if index not in cached]
        fetched: dict[int, bytes | bytearray] = {}
        if missing:
            low = missing[0]
            for index, data in enumerate(self._chunk_parts(low, missing[-1]), low):
                # A view would keep the whole run it was read in alive: copied.
                fetched[index] = bytes(data) if isinstance(data, memoryview) else data
        parts = []
        for index in range(first, last + 1):
            data = fetched[index] if index in fetched else cached[index]
            cached[index] = data
            cached.move_to_end(index)
            parts.append(data)
        # Only now the oldest go: evicting while filling could drop a chunk this
        # read still needs.
        while len(cached) > self._cache_chunks:
            cached.popitem(last=False)
        return parts

    def _chunk_parts(self, first: int, last: int) -> list[bytes | bytearray | memoryview]:
        """Chunks ``first`` … ``last``: the chunk reader's, libewf's where it cannot
        vouch for one (or reads alone), a failed checksum recorded."""
        size = self._chunk_size
        if self._chunks is None:  # one libewf call for the span, cut into its chunks
            data = self._libewf_read(first * size, min((last + 1) * size, self.size) - first * size)
            return [data[at:at + size] for at in range(0, len(data), size)]
        if self.read_ahead is not None:
            taken = self.read_ahead.read(first, last, self._chunks.failed_checksums.add)
        else:
            chunks = self._chunks.read_chunks(first, last)
            for index, (_, failed) in enumerate(chunks, first):
                if failed:
                    self._chunks.failed_checksums.add(index)
            taken = [data for data, _ in chunks]
        return [data if data is not None else  # not vouched for: libewf reads it
                self._libewf_read(index * size, self._chunks.expected_size(index))
                for index, data in enumerate(taken, first)]

    def _failed_chunks(self) -> set[int]:
        if self._chunks is None:
            return self._libewf_failed
        return self._chunks.failed_checksums | self._libewf_failed \
            if self._libewf_failed else self._chunks.failed_checksums

    def corrupt_chunk_offsets(self) -> list[int]:
        """Media offsets of the chunks read so far whose checksum failed (libewf
        gave zeros for them)."""
        return sorted(i * self._chunk_size for i in self._failed_chunks())

    def corrupt_between(self, start: int, end: int) -> list[int]:
        """:func:`corrupt_chunks_under` for media bytes [start, end)."""
        failed = self._failed_chunks()
        if not failed:
            return []
        size = self._chunk_size
        first, last = start // size, (end - 1) // size
        if last - first > len(failed):
            return sorted(i * size for i in failed if first <= i <= last)
        return [i * size for i in range(first, last + 1) if i in failed]

    def prefetch_between(self, start: int, end: int) -> None:
        """:func:`prefetch` for media bytes [start, end)."""
        if self.read_ahead is not None:
            size = self._chunks.chunk_size
            self.read_ahead.prefetch(start // size, (end - 1) // size)

    def _libewf_read(self, offset: int, length: int) -> bytes:
        try:
            data = self.handle.read_buffer_at_offset(length, offset)
        except (OSError, RuntimeError) as exc:  # libewf's read errors are RuntimeError
            raise OSError(f"EWF read at {offset}: {_first_line(exc)}") from None
        self._note_libewf_errors()
        return data if isinstance(data, bytes) else bytes(data)  # pyewf may give a bytearray

    def _note_libewf_errors(self) -> None:
        """Add the chunks libewf's checksum-error list holds to the failed ones."""
        if self._libewf_errors is None:
            self.unchecked_reads += 1
            return
        try:
            ranges = self._libewf_errors.byte_ranges()
        except OSError:
            self._libewf_errors = None
            self.unchecked_reads += 1
            return
        size = self._chunk_size
        for start, length in ranges:
            if length > 0:
                self._libewf_failed.update(range(start // size, (start + length - 1) // size + 1))

    def close(self) -> None:
        if self.read_ahead is not None:
            self.read_ahead.close()  # before the segments it reads are closed
        if self._chunks is not None:
            self._chunks.close()
        self.handle.close()


def _chunk_reader(paths: Sequence[str], media_size: int, chunk_size: int) -> EwfChunks | None:
    """The fast chunk reader for this set, or None where libewf reads alone (also
    where the volume section's chunk size is not libewf's)."""
    try:
        chunks = EwfChunks(paths, media_size)
    except (UnsupportedLayoutError, OSError):
        return None
    if chunks.chunk_size != chunk_size:
        chunks.close()
        return None
    return chunks


def _first_line(exc: BaseException) -> str:
    # libewf chains one line per call level; the first names the failed step.
    text = str(exc).strip("'\" ")
    return text.split(". ", 1)[0][:300]


class Slice:
    """A window of another source (a partition of a disk, a member stored uncompressed)."""

    def __init__(self, parent: ByteSource, start: int, size: int) -> None:
        self.parent, self.start, self.size = parent, start, size

    def read_at(self, offset: int, length: int) -> bytes:
        length = max(0, min(length, self.size - offset))
        return self.parent.read_at(self.start + offset, length) if length else b""

    def read_into(self, offset: int, buffer: memoryview) -> int:
        length = max(0, min(len(buffer), self.size - offset))
        return read_into(self.parent, self.start + offset, buffer[:length]) if length else 0

    def corrupt_between(self, start: int, end: int) -> list[int]:
        return corrupt_chunks_under(self.parent, self.start + start, self.start + end)

    def prefetch_between(self, start: int, end: int) -> None:
        prefetch(self.parent, self.start + start, self.start + end)


class SourceReader(io.RawIOBase):
    """A seekable read-only file object over a :class:`ByteSource` (for zipfile/tarfile)."""

    def __init__(self, source: ByteSource) -> None:
        self.source, self.position = source, 0

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def tell(self) -> int:
        return self.position

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        base = {io.SEEK_SET: 0, io.SEEK_CUR: self.position, io.SEEK_END: self.source.size}
        self.position = max(0, base[whence] + offset)
        return self.position

    def readinto(self, buffer) -> int:
        data = self.source.read_at(self.position, len(buffer))
        buffer[:len(data)] = data
        self.position += len(data)
        return len(data)


class StreamSource:
    """A member only readable as a stream (a compressed ZIP or TAR member).

    Positioned reads reopen the stream when they go backwards; reading forwards,
    as hashing and analysis do, reads it once. ``stored`` is the span of the
    enclosing source the stream is decoded from: any of its bytes may change all.
    """

    def __init__(self, opener, size: int, stored: ByteSource | None = None) -> None:
        self._opener, self.size, self._stored = opener, size, stored
        self._stream, self._position = None, 0

    def corrupt_between(self, start: int, end: int) -> list[int]:
        return corrupt_chunks_under(self._stored) if self._stored is not None else []

    def prefetch_between(self, start: int, end: int) -> None:
        if self._stored is not None:  # the stream is decoded from all of it
            prefetch(self._stored)

    def read_at(self, offset: int, length: int) -> bytes:
        if self._stream is None or offset < self._position:
            if self._stream is not None:
                self._stream.close()
            self._stream, self._position = self._opener(), 0
        while self._position < offset:  # skip forwards
            skipped = self._stream.read(min(1 << 20, offset - self._position))
            if not skipped:
                return b""
            self._position += len(skipped)
        data = self._stream.read(length)
        self._position += len(data)
        return data
