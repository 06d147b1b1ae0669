"""A container file's own SHA-256, computed on a hashing thread while it is walked.

CPython's hashlib releases the GIL while it hashes a buffer of more than 2 KiB
(``HASHLIB_GIL_MINSIZE``), and so do file reads; inflating an EWF chunk with
libdeflate does not. So with a free core the container's digest costs the walk
little. The thread lives in a one-thread pool per process (made again in a forked
child, where the parent's thread does not exist).
"""

from __future__ import annotations

import os
from concurrent.futures import Future, ThreadPoolExecutor

from lensprint.worker.evidence_io import hash_file

_pool: ThreadPoolExecutor | None = None

# The hashing thread re-takes the GIL after each read and each block hashed; the
# walk holds it while it inflates and hands it over only every 5 ms
# (sys.getswitchinterval), so small blocks would leave the thread waiting.
BACKGROUND_BLOCK_BYTES = 16 << 20


def _forget_pool() -> None:
    global _pool
    _pool = None


os.register_at_fork(after_in_child=_forget_pool)


def hash_in_background(path: str) -> Future:
    """``evidence_io.hash_file(path)`` on the hashing thread, in large blocks."""
    global _pool
    if _pool is None:
        _pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="lensprint-hash")
    return _pool.submit(hash_file, path, block_bytes=BACKGROUND_BLOCK_BYTES)
