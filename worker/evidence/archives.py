"""ZIP and TAR archives read in place (zipfile, tarfile), never extracted to disk.

Stored members (ZIP method 0, every member of a plain TAR) are windows of the
archive, so they can be read at any offset (a disk image inside a ZIP); deflated
ZIP members are streams. zipfile stops every member at its recorded size, so the
declared sizes bound what is read (the archive-bomb budget counts them).
"""

from __future__ import annotations

import io
import struct
import tarfile
import zipfile
from collections.abc import Iterator

from lensprint.worker.evidence.members import ContainerError, Member, Problem
from lensprint.worker.evidence.sources import ByteSource, Slice, SourceReader, StreamSource

_ZIP_LOCAL_HEADER = 30  # PKWARE APPNOTE 4.3.7: fixed part of a local file header
_TAR_END_BYTES = 1024  # POSIX: two zero blocks end the archive
_TAR_TAIL_CHECKED = 1 << 20


def _file_object(source: ByteSource) -> io.BufferedReader:
    return io.BufferedReader(SourceReader(source), buffer_size=1 << 16)


class ZipArchive:
    """A ZIP archive's members."""

    kind = "zip"

    def __init__(self, source: ByteSource) -> None:
        self._source = source
        try:
            self._zip = zipfile.ZipFile(_file_object(source))
        except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
            raise ContainerError(f"unreadable ZIP: {exc}", "corrupt_archive") from None

    def walk(self) -> Iterator[Member | Problem]:
        for info in self._zip.infolist():
            if info.is_dir():
                continue
            if info.flag_bits & 0x1:
                yield Problem(info.filename, "encrypted", "encrypted ZIP member")
                continue
            yield self._member(info)

    def candidates(self, inner_path: str) -> list[Member]:
        return [self._member(info) for info in self._zip.infolist()
                if info.filename == inner_path and not info.is_dir()]

    def _member(self, info: zipfile.ZipInfo) -> Member:
        def stored() -> Slice:
            """The member's bytes as stored (compressed or not) in the archive."""
            header = self._source.read_at(info.header_offset, _ZIP_LOCAL_HEADER)
            if len(header) < _ZIP_LOCAL_HEADER or not header.startswith(b"PK\x03\x04"):
                raise OSError(f"bad local header of ZIP member {info.filename}")
            name_length, extra_length = struct.unpack_from("<HH", header, 26)
            start = info.header_offset + _ZIP_LOCAL_HEADER + name_length + extra_length
            return Slice(self._source, start, info.compress_size)

        if info.compress_type == zipfile.ZIP_STORED:
            opener = stored
        else:
            def opener() -> ByteSource:
                return StreamSource(lambda: self._zip.open(info), info.file_size, stored())
        return Member(info.filename, info.file_size, opener)


class TarArchive:
    """A plain (uncompressed) POSIX TAR archive's regular members."""

    kind = "tar"

    def __init__(self, source: ByteSource) -> None:
        self._source = source
        try:
            self._tar = tarfile.open(fileobj=_file_object(source), mode="r:")
        except (tarfile.TarError, OSError, ValueError, EOFError) as exc:
            raise ContainerError(f"unreadable TAR: {exc}", "corrupt_archive") from None

    def walk(self) -> Iterator[Member | Problem]:
        # Iterating reads one header at a time (members are not all listed first).
        try:
            for info in self._tar:
                if info.isreg():
                    yield self._member(info)
        except (tarfile.TarError, OSError, EOFError) as exc:
            yield Problem("", "corrupt_archive", f"TAR ends in a broken header: {exc}")
            return
        # tarfile ends quietly at the first header it cannot read: what follows must
        # be the end-of-archive zero blocks, else the rest of the archive is unread.
        rest = self._source.size - self._tar.offset
        tail = self._source.read_at(self._tar.offset, min(rest, _TAR_TAIL_CHECKED))
        if rest < _TAR_END_BYTES or tail.count(0) != len(tail):
            yield Problem("", "corrupt_archive",
                          f"TAR stops at byte {self._tar.offset} of {self._source.size}: "
                          "a broken or cut header, the rest is not walked")

    def candidates(self, inner_path: str) -> list[Member]:
        try:
            members = self._tar.getmembers()
        except (tarfile.TarError, OSError, EOFError):
            members = self._tar.members  # the readable ones before the damage
        return [self._member(info) for info in members
                if info.name == inner_path and info.isreg()]

    def _member(self, info: tarfile.TarInfo) -> Member:
        return Member(info.name, info.size,
                      lambda: Slice(self._source, info.offset_data, info.size))
