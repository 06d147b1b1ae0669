"""Keep a worker process's heap across photos (glibc's ``mallopt``).

Why: glibc serves an allocation above its mmap threshold with a fresh ``mmap``
and gives it back with ``munmap`` when it is freed. The threshold is dynamic but
at most 32 MB on 64-bit systems (``DEFAULT_MMAP_THRESHOLD_MAX``), and the
buffers of one photo are larger: a 12 MP decode is 36 MB, its float planes 48
MB and more. So a worker process that analyses photo after photo maps, zeroes
(a page fault per 4 KB page) and unmaps the same buffers for every photo: about
9,700 page faults and 30 ms of a 12 MP decode's 71 ms on this machine (issue
14). With a fixed mmap threshold above those buffers they come from the heap,
and with a trim threshold above them the freed heap is kept for the next photo
instead of being handed back to the kernel.

The environment variables ``MALLOC_MMAP_THRESHOLD_`` and ``MALLOC_TRIM_THRESHOLD_``
do the same, but are read only when a process starts; ``mallopt`` sets them in a
process already running (a spawned pool child, a forked Celery child), which is
where :func:`keep_heap` is called.

References
----------
mallopt(3), Linux man-pages: ``M_MMAP_THRESHOLD`` ("Setting this parameter
disables dynamic adjustment", -3) and ``M_TRIM_THRESHOLD`` (-1); "Memory
Allocation Tunables", The GNU C Library Reference Manual.
"""

from __future__ import annotations

import ctypes
import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass

log = logging.getLogger(__name__)

#: ``LENSPRINT_KEEP_HEAP=0`` leaves glibc's defaults alone.
KEEP_HEAP_ENV = "LENSPRINT_KEEP_HEAP"

# mallopt(3) parameter numbers (glibc's malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3

#: Allocations up to this size come from the heap. Above a 12 MP photo's
#: float64 plane (4032 x 3024 x 8 = 97.5 MB) and a 50 MP photo's RGB raster
#: (150 MB). Chosen by ``bench/worker_heap.py`` (``bench/results/worker_heap.json``):
#: 64 MB / 128 MB kept the 12 MP photos' pages too, but at 50 MP still paid 39,000
#: page faults a photo (0.95x the CPU of glibc's defaults, against 0.76x here).
MMAP_THRESHOLD_BYTES = 256 << 20
#: Free heap above this much is returned to the kernel. Chosen by the same bench;
#: it stays well below the per-task memory limit's default (WorkerLimits) so the
#: memory a process keeps between photos cannot by itself push that limit.
TRIM_THRESHOLD_BYTES = 512 << 20


@dataclass(frozen=True)
class HeapSetting:
    """What :func:`keep_heap` did in this process."""

    applied: bool
    reason: str


def _glibc() -> ctypes.CDLL | None:
    try:
        libc = ctypes.CDLL(None)
        version = libc.gnu_get_libc_version  # glibc only (not musl, not macOS)
    except (OSError, AttributeError):
        return None
    version.restype = ctypes.c_char_p
    libc.mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    libc.mallopt.restype = ctypes.c_int
    return libc


def keep_heap(environ: Mapping[str, str] | None = None, *,
              mmap_threshold: int = MMAP_THRESHOLD_BYTES,
              trim_threshold: int = TRIM_THRESHOLD_BYTES) -> HeapSetting:
    """Make this process keep its heap across photos, unless turned off.

    Parameters
    ----------
    environ : mapping, optional
        Where ``LENSPRINT_KEEP_HEAP`` is read (default ``os.environ``); ``0``,
        ``false``, ``no`` or ``off`` leave glibc's defaults.
    mmap_threshold, trim_threshold : int
        Bytes, for ``M_MMAP_THRESHOLD`` and ``M_TRIM_THRESHOLD``.

    Returns
    -------
    HeapSetting
        Whether the thresholds were set, and why not. On a libc that is not
        glibc, or when ``mallopt`` refuses a value, nothing is changed and one
        log line says so: the analysis is the same, only slower.
    """
    environ = os.environ if environ is None else environ
    if environ.get(KEEP_HEAP_ENV, "1").strip().lower() in {"0", "false", "no", "off"}:
        return HeapSetting(False, f"{KEEP_HEAP_ENV}=0")
    libc = _glibc()
    if libc is None:
        log.info("heap not kept across photos: the C library is not glibc")
        return HeapSetting(False, "not glibc")
    # Trim first: were the mmap threshold set alone, glibc would raise the trim
    # threshold to twice it only while it adjusts dynamically, which this turns off.
    for name, parameter, value in (("M_TRIM_THRESHOLD", _M_TRIM_THRESHOLD, trim_threshold),
                                   ("M_MMAP_THRESHOLD", _M_MMAP_THRESHOLD, mmap_threshold)):
        if libc.mallopt(parameter, value) != 1:
            log.info("heap not kept across photos: mallopt(%s, %d) refused", name, value)
            return HeapSetting(False, f"mallopt({name}) refused")
    return HeapSetting(True, f"mmap threshold {mmap_threshold >> 20} MB, "
                             f"trim threshold {trim_threshold >> 20} MB")
