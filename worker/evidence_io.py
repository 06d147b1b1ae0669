"""Reading evidence files: read-only, hashed while read, never modified."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import cast

from lensprint.worker.analysis.errors import AnalysisError

_CHUNK_BYTES = 1 << 20


def open_read_only(path: Path) -> int:
    """Open ``path`` read-only (without updating its access time where permitted)."""
    # O_NOATIME keeps even the access time of the evidence untouched where allowed.
    flags = os.O_RDONLY | getattr(os, "O_CLOEXEC", 0)
    noatime = getattr(os, "O_NOATIME", 0)
    try:
        return os.open(path, flags | noatime)
    except PermissionError:
        if not noatime:
            raise
        return os.open(path, flags)


def hash_file(path: str | os.PathLike[str], head_bytes: int = 64) -> tuple[str, int, bytes]:
    """Stream a file's SHA-256, opened read-only.

    Returns
    -------
    tuple
        (hex digest, size in bytes, the first ``head_bytes`` bytes for format sniffing).
    """
    # Never handed off, so the digest is computed here: a str, never a Future.
    digest, size, head = hash_file_handing_off(path, head_bytes, lambda head: False)
    return cast(str, digest), size, head


def hash_file_handing_off(path: str | os.PathLike[str], head_bytes: int,
                          hand_off: Callable[[bytes], bool]
                          ) -> tuple[str | Future[str], int, bytes]:
    """Stream a file's SHA-256 (read-only); ``hand_off(head)`` may send the rest away.

    When ``hand_off`` returns True for the file's first bytes, the rest of the file
    is hashed on a thread and the digest returned is a ``Future``: the caller can
    start on the file (a disk image's walk) while its sha256 is computed. hashlib
    and the reads release the GIL, so on a free core that costs the caller nothing.

    Returns
    -------
    tuple
        (hex digest or its future, size in bytes, the first ``head_bytes`` bytes).
        The future raises OSError if a later read fails.
    """
    digest = hashlib.sha256()
    handle = os.fdopen(open_read_only(Path(path)), "rb", buffering=0)
    try:
        first = handle.read(_CHUNK_BYTES)
        head = first[:head_bytes]
        digest.update(first)
        if hand_off(head):
            size = os.fstat(handle.fileno()).st_size
            pool = ThreadPoolExecutor(1, thread_name_prefix="sha256")
            future = pool.submit(_hash_rest, handle, digest)
            pool.shutdown(wait=False)  # the thread ends with its one task
            handle = None  # the thread closes it
            return future, size, head
        size = len(first) + _stream_into(handle, digest)
        return digest.hexdigest(), size, head
    finally:
        if handle is not None:
            handle.close()


def _stream_into(handle, digest) -> int:
    size = 0
    while chunk := handle.read(_CHUNK_BYTES):
        digest.update(chunk)
        size += len(chunk)
    return size


def _hash_rest(handle, digest) -> str:
    with handle:
        _stream_into(handle, digest)
    return digest.hexdigest()


def _read_at_most(handle, expected: int, limit: int) -> bytes:
    """Read up to ``limit`` bytes, allocating for the ``expected`` size, not the limit.

    (``read(limit)`` would reserve ``limit`` bytes at once: 1 GiB of address space
    per file, which alone exceeds a worker's memory limit.)
    """
    chunks = [handle.read(min(expected, limit))]
    total = len(chunks[0])
    while total < limit:  # the file may have grown since fstat
        chunk = handle.read(min(_CHUNK_BYTES, limit - total))
        if not chunk:
            break
        chunks.append(chunk)
        total += len(chunk)
    return chunks[0] if len(chunks) == 1 else b"".join(chunks)


def read_evidence(path: str | os.PathLike[str], *, expected_sha256: str | None,
                  max_bytes: int) -> bytes:
    """Read a whole evidence file read-only and check its bytes against the ingest digest.

    Raises
    ------
    AnalysisError
        ``file_missing``, ``permission_denied``, ``too_large``, ``read_failed`` or
        ``hash_changed`` (the bytes differ from the SHA-256 recorded at ingest).
    """
    path = Path(path)
    try:
        fd = open_read_only(path)
    except FileNotFoundError:
        raise AnalysisError(f"file not found: {path}", code="file_missing") from None
    except PermissionError:
        raise AnalysisError(f"permission denied: {path}", code="permission_denied") from None
    except OSError as exc:
        raise AnalysisError(f"cannot open {path}: {exc.strerror}", code="read_failed") from None
    with os.fdopen(fd, "rb") as handle:
        size = os.fstat(handle.fileno()).st_size
        if size > max_bytes:
            raise AnalysisError(f"file is {size} bytes, above the limit of {max_bytes}",
                                code="too_large")
        try:
            data = _read_at_most(handle, size, max_bytes + 1)
        except OSError as exc:
            raise AnalysisError(f"cannot read {path}: {exc.strerror}", code="read_failed") from None
        except MemoryError:
            raise AnalysisError(f"no memory to read the {size} bytes of {path}",
                                code="memory_limit") from None
    if len(data) > max_bytes:
        raise AnalysisError(f"file grew beyond the limit of {max_bytes} bytes", code="too_large")
    if expected_sha256 is not None:
        actual = hashlib.sha256(data).hexdigest()
        if actual != expected_sha256:
            raise AnalysisError(
                f"file bytes changed since ingest: sha256 is {actual}, recorded {expected_sha256}",
                code="hash_changed",
            )
    return data
