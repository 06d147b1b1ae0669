"""A container as evidence: digests of its files, EWF acquisition record, stored-hash check.

EWF stores the MD5 (and optionally SHA-1) of the acquired media in its hash/digest
sections; verification recomputes them over the media stream, as ``ewfverify``
does, chunk by chunk (flat memory, progress reported).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from lensprint.worker.evidence.sources import EwfMedia
from lensprint.worker.evidence_io import hash_file

_VERIFY_CHUNK = 4 << 20

VERIFIED = "verified"
MISMATCH = "mismatch"
NO_STORED_HASH = "no_stored_hash"
SKIPPED = "skipped"
READ_FAILED = "read_failed"


def segment_digests(paths: Sequence[str]) -> list[dict[str, object]]:
    """Name, size and sha256 of every file of a (split) container, streamed read-only."""
    result = []
    for path in paths:
        sha256, size, _ = hash_file(path)
        result.append({"name": os.path.basename(path), "size": size, "sha256": sha256})
    return result


def ewf_acquisition(media: EwfMedia) -> tuple[dict[str, str], dict[str, str]]:
    """(header values such as case_number, examiner_name, acquiry_date; stored hashes)."""
    headers = {str(k): str(v) for k, v in (media.handle.get_header_values() or {}).items()}
    hashes = {str(k).upper(): str(v).lower()
              for k, v in (media.handle.get_hash_values() or {}).items() if v}
    return headers, hashes


@dataclass(frozen=True)
class Verification:
    """Outcome of checking the stored hashes against the media."""

    status: str
    detail: str | None


def verify_ewf(media: EwfMedia, stored: dict[str, str],
               on_progress: Callable[[int, int], None] | None = None) -> Verification:
    """Recompute the stored MD5/SHA-1 over the media stream and compare them.

    Parameters
    ----------
    media : EwfMedia
    stored : dict
        ``{"MD5": hex, "SHA1": hex}`` as stored in the image (either may be absent).
    on_progress : callable, optional
        Called with (bytes read, media size) after every chunk.
    """
    wanted = {name: hashlib.new(name.lower())
              for name in ("MD5", "SHA1") if name in stored}
    if not wanted:
        return Verification(NO_STORED_HASH, "the image stores no MD5 or SHA-1")
    offset = 0
    try:
        while offset < media.size:
            chunk = media.read_at(offset, min(_VERIFY_CHUNK, media.size - offset))
            if not chunk:
                return Verification(READ_FAILED, f"media ends at {offset} of {media.size} bytes")
            for digest in wanted.values():
                digest.update(chunk)
            offset += len(chunk)
            if on_progress:
                on_progress(offset, media.size)
    except OSError as exc:
        return Verification(READ_FAILED, f"read error at {offset}: {exc}")
    computed = {name: digest.hexdigest() for name, digest in wanted.items()}
    bad = [f"{name} stored {stored[name]} computed {value}"
           for name, value in computed.items() if value != stored[name]]
    if bad:
        return Verification(MISMATCH, "; ".join(bad))
    return Verification(VERIFIED, ", ".join(f"{name} {value}" for name, value in
                                            computed.items()))

