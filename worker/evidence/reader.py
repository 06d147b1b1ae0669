"""The worker's side: read one file again by its evidence path, through its containers.

A worker process keeps the containers it opened (LRU, a few at a time), so the
files of one disk image cost one open of the image, not one per file. A cached
container is re-opened when its host file changed (device, inode, size, mtime).
"""

from __future__ import annotations

import hashlib
import os
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

from lensprint.worker.analysis.errors import AnalysisError
from lensprint.worker.evidence import sniff
from lensprint.worker.evidence.members import Container, ContainerError, Member
from lensprint.worker.evidence.opening import open_container, open_media
from lensprint.worker.evidence.paths import SEPARATOR, split_host
from lensprint.worker.evidence.sources import corrupt_chunks_under
from lensprint.worker.evidence_io import open_read_only, read_evidence

_CHUNK_BYTES = 4 << 20  # fewer TSK calls: a read crosses Python, TSK and libewf
_CACHED_HOSTS = 4
_CACHED_NESTED = 16


def host_identity(path: str) -> tuple[int, int, int, int]:
    """What tells that a host file is still the one that was opened."""
    info = os.stat(path)
    return info.st_dev, info.st_ino, info.st_size, info.st_mtime_ns


def open_nested(member: Member, *, carve: bool = False) -> Container:
    """The container a member holds (a ZIP in a partition, an image in a ZIP).

    Raises
    ------
    ContainerError
        If the member is no container this reader opens.
    """
    source = member.open()
    kind = sniff.container_kind(source.read_at(0, sniff.HEAD_BYTES))
    if kind is None:
        raise ContainerError(f"{member.inner_path} is not a container", "not_a_container")
    if kind == sniff.EWF:
        raise ContainerError("an EWF set inside a container is not opened (its segments "
                             "would have to be found inside the container)", "nested_ewf")
    return open_container(source, kind, carve=carve)


@dataclass
class _OpenHost:
    identity: tuple[int, int, int, int]
    container: Container
    nested: OrderedDict[str, Container] = field(default_factory=OrderedDict)


class ContainerCache:
    """Opened host containers of this process, least recently used dropped first."""

    def __init__(self, max_hosts: int = _CACHED_HOSTS) -> None:
        self._hosts: OrderedDict[str, _OpenHost] = OrderedDict()
        self._max_hosts = max_hosts
        self.opens = 0  # how often a host was opened (a test checks the caching)

    def host(self, path: str) -> _OpenHost:
        identity = host_identity(path)
        cached = self._hosts.get(path)
        if cached is not None and cached.identity == identity:
            self._hosts.move_to_end(path)
            return cached
        fd = open_read_only(Path(path))
        try:
            kind = sniff.container_kind(os.pread(fd, sniff.HEAD_BYTES, 0))
        finally:
            os.close(fd)
        if kind is None:
            raise ContainerError(f"{path} is not a container", "not_a_container")
        source, _segments = open_media(path, kind)
        opened = _OpenHost(identity, open_container(source, kind))
        self.opens += 1
        self._hosts[path] = opened
        while len(self._hosts) > self._max_hosts:
            self._hosts.popitem(last=False)
        return opened

    def candidates(self, path: str) -> list[Member]:
        """The members an evidence path names (empty if it names none)."""
        split = split_host(path)
        if split is None:
            return []
        host_path, rest = split
        host = self.host(host_path)
        return _resolve(host, host.container, host_path, rest)


def _resolve(host: _OpenHost, container: Container, prefix: str, rest: str) -> list[Member]:
    found = container.candidates(rest)
    if found:
        return found
    start = 0  # the rest crosses a nested container: try each "!/" in turn
    while (index := rest.find(SEPARATOR, start)) != -1:
        outer, inner = rest[:index], rest[index + len(SEPARATOR):]
        key = f"{prefix}{SEPARATOR}{outer}"
        nested = host.nested.get(key)
        if nested is None:
            for member in container.candidates(outer):
                try:
                    nested = open_nested(member)
                    break
                except (ContainerError, OSError):
                    continue
        if nested is not None:
            host.nested[key] = nested
            while len(host.nested) > _CACHED_NESTED:
                host.nested.popitem(last=False)
            found = _resolve(host, nested, key, inner)
            if found:
                return found
        start = index + 1
    return []


_CACHE = ContainerCache()


def process_cache() -> ContainerCache:
    """This process's cache (worker processes reuse it across jobs)."""
    return _CACHE


def read_member(member: Member, max_bytes: int) -> tuple[bytes, list[int]]:
    """All bytes of ``member``, streamed in chunks, and the media offsets of the
    EWF chunks under them that failed their checksum (libewf read them as zeros).

    Raises
    ------
    AnalysisError
        ``too_large`` or ``read_failed``.
    """
    if member.size > max_bytes:
        raise AnalysisError(f"file is {member.size} bytes, above the limit of {max_bytes}",
                            code="too_large")
    try:
        source = member.open()
        chunks, offset = [], 0
        while offset < member.size:
            chunk = source.read_at(offset, min(_CHUNK_BYTES, member.size - offset))
            if not chunk:
                break
            chunks.append(chunk)
            offset += len(chunk)
    except (OSError, ContainerError, EOFError) as exc:
        raise AnalysisError(f"cannot read {member.inner_path} in its container: {exc}",
                            code="read_failed") from None
    if offset < member.size:
        raise AnalysisError(f"{member.inner_path}: only {offset} of {member.size} bytes "
                            "readable in its container", code="read_failed")
    return b"".join(chunks), corrupt_chunks_under(source, 0, member.size)


def read_evidence_at(path: str, *, expected_sha256: str | None, max_bytes: int,
                     cache: ContainerCache | None = None) -> bytes:
    """Read the evidence at ``path`` (a plain file or a file inside containers).

    Among the entries a container path names (a deleted entry may share its name
    with another), the one whose bytes match the ingest digest is read.

    Raises
    ------
    AnalysisError
        ``file_missing``, ``container_unreadable``, ``too_large``, ``read_failed``,
        ``hash_changed``, or ``corrupt_chunks`` (the bytes match the ingest digest,
        but part of them came from EWF chunks that fail their checksum, read as
        zeros: analysing them would attribute bytes the camera never wrote).
    """
    if split_host(path) is None:
        return read_evidence(path, expected_sha256=expected_sha256, max_bytes=max_bytes)
    cache = cache or _CACHE
    try:
        members = cache.candidates(path)
    except FileNotFoundError:
        raise AnalysisError(f"container not found: {path}", code="file_missing") from None
    except ContainerError as exc:
        raise AnalysisError(f"cannot open the container of {path}: {exc}",
                            code="container_unreadable") from None
    except OSError as exc:
        raise AnalysisError(f"cannot open the container of {path}: {exc}",
                            code="container_unreadable") from None
    if not members:
        raise AnalysisError(f"no such file in its container: {path}", code="file_missing")
    first: bytes | None = None
    first_error: AnalysisError | None = None
    for member in members:
        try:
            data, corrupt = read_member(member, max_bytes)
        except AnalysisError as exc:
            first_error = first_error or exc
            continue
        if expected_sha256 is None or hashlib.sha256(data).hexdigest() == expected_sha256:
            if corrupt:
                raise AnalysisError(
                    f"{len(corrupt)} EWF chunk(s) under this file's bytes fail their "
                    f"checksum (media offsets {', '.join(map(str, corrupt[:20]))}); libewf "
                    "reads them as zeros, so the bytes (sha256 as read "
                    f"{hashlib.sha256(data).hexdigest()}) are not what was acquired",
                    code="corrupt_chunks")
            return data
        first = first if first is not None else data
    if first is None:
        raise first_error
    actual = hashlib.sha256(first).hexdigest()
    raise AnalysisError(
        f"file bytes changed since ingest: sha256 is {actual}, recorded {expected_sha256}",
        code="hash_changed")
