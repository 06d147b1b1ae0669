"""Walking a disk image or archive at ingest: its record, its files hashed, its problems.

Recursion follows content: a member that is itself a ZIP, a TAR or a raw disk image
is opened in place and walked, up to ``max_depth`` containers deep. Archive bombs
are bounded three ways over one top-level container: nesting depth, the total of
the archive members' uncompressed sizes, and the number of files.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

from lensprint.plugin.walk import FoundPath
from lensprint.worker.analysis.container_layout import sniff_format
from lensprint.worker.evidence import integrity, sniff
from lensprint.worker.evidence.members import Container, ContainerError, Member, Problem
from lensprint.worker.evidence.opening import open_container, open_media
from lensprint.worker.evidence.paths import inside
from lensprint.worker.evidence.reader import open_nested
from lensprint.worker.evidence.sources import (
    ByteSource,
    EwfMedia,
    corrupt_chunks_under,
    prefetch,
    read_buffer,
    read_into,
)

_CHUNK_BYTES = 4 << 20  # fewer TSK calls: a read crosses Python, TSK and libewf

# Names that promise a disk image: such a file whose content TSK cannot read is
# recorded with the reason (a corrupt image), other files with a stray 0x55AA at
# offset 510 are just not containers.
DISK_IMAGE_SUFFIXES = frozenset({".dd", ".raw", ".img", ".bin", ".iso", ".dmg", ".000",
                                 ".001", ".e01", ".ex01", ".vhd"})


def read_ahead_enabled() -> bool:
    """Whether an EWF image's chunks are inflated ahead on a worker thread.

    The thread works only while the machine has a core to spare
    (:class:`~lensprint.worker.evidence.read_ahead.SpareCoreGate`);
    ``LENSPRINT_EWF_READ_AHEAD=0`` turns it off altogether.
    """
    return os.environ.get("LENSPRINT_EWF_READ_AHEAD", "1").strip() != "0"


def _env_int(name: str, default: int) -> int:
    value = os.environ.get(name, "").strip()
    return int(value) if value else default


@dataclass(frozen=True)
class ContainerLimits:
    """Bounds of one top-level container's walk (environment overrides)."""

    max_depth: int = 4
    max_archive_bytes: int = 1 << 40
    max_files: int = 1_000_000

    @classmethod
    def from_env(cls) -> ContainerLimits:
        """``LENSPRINT_MAX_CONTAINER_DEPTH``, ``…_ARCHIVE_BYTES``, ``…_CONTAINER_FILES``."""
        return cls(_env_int("LENSPRINT_MAX_CONTAINER_DEPTH", cls.max_depth),
                   _env_int("LENSPRINT_MAX_ARCHIVE_BYTES", cls.max_archive_bytes),
                   _env_int("LENSPRINT_MAX_CONTAINER_FILES", cls.max_files))


@dataclass
class ContainerRecord:
    """What the case records about one container (schema.containers.ContainerEvidence)."""

    path: str
    kind: str
    sha256: str
    size_bytes: int
    segments: list[dict[str, Any]]
    media_size_bytes: int | None = None
    volume_system: str | None = None
    acquisition: dict[str, str] = field(default_factory=dict)
    stored_md5: str | None = None
    stored_sha1: str | None = None
    verification: str = integrity.NO_STORED_HASH
    verification_detail: str | None = None
    # A host file's sha256 still being computed while it is walked: ``sha256`` is
    # empty until :meth:`settle` (store_container settles first).
    sha256_pending: Callable[[], str] | None = None

    def settle(self) -> None:
        """Wait for a pending sha256 and put it in place.

        Raises
        ------
        OSError
            If the host file could not be read to its end.
        """
        if self.sha256_pending is not None:
            self.sha256 = self.sha256_pending()
            self.segments[0]["sha256"] = self.sha256
            self.sha256_pending = None


@dataclass(frozen=True)
class MemberHashed:
    """A file inside a container, hashed; ``container`` is its innermost container's path."""

    path: str
    sha256: str
    size_bytes: int
    format: str | None
    container: str
    deleted: bool
    inode: int | None
    carved: bool = False


Event = ContainerRecord | MemberHashed | FoundPath


@dataclass
class _Budget:
    limits: ContainerLimits
    carve: bool = False
    archive_bytes: int = 0
    files: int = 0
    exceeded: str | None = None
    # Files whose bytes lie (partly) in EWF chunks read as zeros.
    over_corrupt_chunks: list[str] = field(default_factory=list)
    # Every file of the walk is read through this one buffer.
    buffer: memoryview = field(default_factory=lambda: read_buffer(_CHUNK_BYTES))


def _hash_member(member: Member, source: ByteSource,
                 buffer: memoryview) -> tuple[str, bytes, list[int]]:
    """(sha256 of the bytes as read from ``member.open()``'s ``source``, their head,
    media offsets of corrupt EWF chunks under them); read through ``buffer``, which
    the walk reuses for every file (no fresh allocation, no joined copy per read)."""
    digest = hashlib.sha256()
    head, offset = b"", 0
    while offset < member.size:
        count = read_into(source, offset, buffer[:min(len(buffer), member.size - offset)])
        if not count:
            raise OSError(f"only {offset} of {member.size} bytes readable")
        if offset == 0:
            head = bytes(buffer[:min(count, sniff.HEAD_BYTES)])
        digest.update(buffer[:count])
        offset += count
    return digest.hexdigest(), head, corrupt_chunks_under(source, 0, member.size)


def walk_container(path: str, kind: str, sha256: str | Callable[[], str], size: int, *,
                   verify: bool = True,
                   limits: ContainerLimits | None = None,
                   on_verify: Callable[[int, int], None] | None = None,
                   carve: bool = False) -> Iterator[Event]:
    """Yield the record of the host container at ``path``, then its files and problems.

    Parameters
    ----------
    path : str
        The container file (an EWF set's first segment, a split raw's first part).
    kind : str
        ``sniff.container_kind`` of its first bytes.
    sha256, size : str or callable, int
        Of the file at ``path``, hashed by the caller; a callable gives the sha256
        once computed (the record is yielded with it pending, see
        :meth:`ContainerRecord.settle`).
    verify : bool
        Recompute an EWF image's stored MD5/SHA-1 (streamed); False records ``skipped``.
    carve : bool
        Also carve JPEGs from the space no file claims in each file system.
    """
    limits = limits or ContainerLimits.from_env()
    try:
        media, files = open_media(path, kind, read_ahead=read_ahead_enabled())
    except ContainerError as exc:
        yield FoundPath(path, exc.code, str(exc))
        return
    pending = None if isinstance(sha256, str) else sha256
    known = "" if pending else sha256
    record = ContainerRecord(path, kind, known, size,
                             [{"name": os.path.basename(path), "size": size, "sha256": known}],
                             media_size_bytes=media.size, sha256_pending=pending)
    try:
        if len(files) > 1:
            record.segments += integrity.segment_digests(files[1:])
        if isinstance(media, EwfMedia):
            record.acquisition, stored = integrity.ewf_acquisition(media)
            record.stored_md5, record.stored_sha1 = stored.get("MD5"), stored.get("SHA1")
            if verify:
                outcome = integrity.verify_ewf(media, stored, on_verify)
                record.verification, record.verification_detail = outcome.status, outcome.detail
            else:
                record.verification = integrity.SKIPPED
                record.verification_detail = "verification skipped (--no-verify)"
        try:
            container = open_container(media, kind, carve=carve)
        except ContainerError as exc:
            yield record
            yield FoundPath(path, exc.code, str(exc))
            return
        record.volume_system = getattr(container, "volume_system", None)
        yield record
        budget = _Budget(limits, carve)
        yield from _walk(container, path, 1, budget)
        if isinstance(media, EwfMedia) and (corrupt := media.corrupt_chunk_offsets()):
            yield FoundPath(path, "corrupt_chunks",
                            _corrupt_chunks_text(corrupt, budget.over_corrupt_chunks))
        if isinstance(media, EwfMedia) and media.unchecked_reads:
            yield FoundPath(path, "unchecked_chunks",
                            f"{media.unchecked_reads} read(s) of chunks libewf inflated alone, "
                            "and libewf's checksum errors are not readable from this pyewf "
                            "build: a corrupt chunk among them would read as zeros unnoticed "
                            "(only the stored-hash verification would show it)")
    finally:
        media.close()


def _listed(items: list, most: int) -> str:
    return ", ".join(map(str, items[:most])) + (" …" if len(items) > most else "")


def _corrupt_chunks_text(offsets: list[int], files: list[str]) -> str:
    text = (f"{len(offsets)} EWF chunk(s) fail their checksum (media offsets "
            f"{_listed(offsets, 20)}); libewf reads them as zeros, so files or folders "
            "there may be missing or wrong")
    if files:
        text += (f"; {len(files)} file(s) lie in them, registered with the hash of "
                 f"their bytes as read and failed as corrupt_chunks: {_listed(files, 20)}")
    return text


def _opened_ahead(items: Iterator[Member | Problem]) -> Iterator[tuple[Member | Problem,
                                                                      ByteSource | None]]:
    """Each item with its member's source opened, the next member's bytes announced
    (:func:`prefetch`) before this one is handed on: an EWF image inflates them on
    its read-ahead thread while this one is hashed and registered."""
    current: tuple[Member | Problem, ByteSource | None] | None = None
    for item in items:
        source = None
        if isinstance(item, Member):
            try:
                source = item.open()
                prefetch(source)
            except (OSError, ContainerError):
                source = None  # opened again by its reader, which records why it fails
        if current is not None:
            yield current
        current = (item, source)
    if current is not None:
        yield current


def _walk(container: Container, prefix: str, depth: int, budget: _Budget) -> Iterator[Event]:
    archive = container.kind in sniff.ARCHIVES
    for item, source in _opened_ahead(container.walk()):
        if isinstance(item, Problem):
            yield FoundPath(inside(prefix, item.inner_path) if item.inner_path else prefix,
                            item.code, item.message)
            continue
        budget.files += 1
        budget.archive_bytes += item.size if archive else 0
        if budget.files > budget.limits.max_files:
            budget.exceeded = f"more than {budget.limits.max_files} files"
        elif budget.archive_bytes > budget.limits.max_archive_bytes:
            budget.exceeded = (f"archive members total more than "
                               f"{budget.limits.max_archive_bytes} uncompressed bytes")
        if budget.exceeded:
            yield FoundPath(prefix, "archive_bomb", f"walk stopped: {budget.exceeded}")
            return
        yield from _member_events(item, source, prefix, depth, budget)
        if budget.exceeded:
            return


def _member_events(member: Member, source: ByteSource | None, prefix: str, depth: int,
                   budget: _Budget) -> Iterator[Event]:
    path = inside(prefix, member.inner_path)
    try:
        sha256, head, corrupt = _hash_member(member, source or member.open(), budget.buffer)
    except (OSError, ContainerError) as exc:
        code = "deleted_unreadable" if member.deleted else "read_failed"
        yield FoundPath(path, code, f"cannot read inside its container: {exc}")
        return
    if corrupt:
        budget.over_corrupt_chunks.append(path)
    image_format = sniff_format(head[:64])
    kind = None if image_format else sniff.container_kind(head)
    if kind is not None:
        if depth >= budget.limits.max_depth:
            yield FoundPath(path, "archive_bomb",
                            f"container nested deeper than {budget.limits.max_depth}")
            return
        try:
            nested = open_nested(member, carve=budget.carve)
        except (ContainerError, OSError) as exc:
            weak = kind == sniff.DISK and sniff.disk_signature(head) == "boot_sector"
            if not weak:
                yield FoundPath(path, getattr(exc, "code", "read_failed"), str(exc))
                return
        else:
            yield ContainerRecord(path, nested.kind, sha256, member.size,
                                  [{"name": member.inner_path.rsplit("/", 1)[-1],
                                    "size": member.size, "sha256": sha256}],
                                  media_size_bytes=member.size,
                                  volume_system=getattr(nested, "volume_system", None))
            yield from _walk(nested, path, depth + 1, budget)
            return
    yield MemberHashed(path, sha256, member.size, image_format, prefix, member.deleted,
                       member.inode, member.carved)
