"""Reading evidence files: read-only, hashed while read, never modified."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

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
    digest = hashlib.sha256()
    size = 0
    head = b""
    fd = open_read_only(Path(path))
    with os.fdopen(fd, "rb", buffering=0) as handle:
        while chunk := handle.read(_CHUNK_BYTES):
            if size == 0:
                head = chunk[:head_bytes]
            digest.update(chunk)
            size += len(chunk)
    return digest.hexdigest(), size, head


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
