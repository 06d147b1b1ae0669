"""Per-thread pools of reusable work arrays for the image quality measures.

The IQM passes (:mod:`lensprint.worker.analysis.kharrazi.iqm_features` and the
modules it calls) need several multi-megabyte temporaries per channel and
strip.  :class:`_Scratch` hands them out by name and keeps them, and
:func:`_thread_scratch` keeps one pool per thread from call to call, so a
worker analysing image after image reuses the same memory and threads never
share buffers.
"""

from __future__ import annotations

import math
import threading

import numpy as np


class _Scratch:
    """Work arrays reused for every channel and strip, and from call to call
    in the same thread (:func:`_thread_scratch`).

    Fresh multi-megabyte temporaries cost their first-touch page faults each
    time (about a third of the run time when measured).  Each named buffer is
    one flat allocation, grown when a larger shape is asked for and handed out
    as a reshaped view, so the whole-image and the strip passes share memory.
    """

    def __init__(self) -> None:
        self._buffers: dict[tuple[str, np.dtype], np.ndarray] = {}

    def __call__(self, name: str, shape: tuple[int, ...], dtype=np.float32) -> np.ndarray:
        key = (name, np.dtype(dtype))
        size = math.prod(shape)
        if key not in self._buffers or self._buffers[key].size < size:
            self._buffers[key] = np.empty(size, dtype)
        return self._buffers[key][:size].reshape(shape)

    @property
    def nbytes(self) -> int:
        """Memory held by the pool."""
        return sum(buffer.nbytes for buffer in self._buffers.values())

    def clear(self) -> None:
        """Release every buffer."""
        self._buffers.clear()


#: A thread's pool is kept between calls (a worker analyses image after image
#: of similar sizes) unless it grew past this; 1600x1200 needs about 70 MB.
_SCRATCH_KEEP_BYTES = 256 * 2**20

_LOCAL = threading.local()


def _thread_scratch() -> _Scratch:
    """This thread's :class:`_Scratch` (created on first use)."""
    scratch = getattr(_LOCAL, "scratch", None)
    if scratch is None:
        scratch = _LOCAL.scratch = _Scratch()
    return scratch
