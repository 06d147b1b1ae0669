"""Arrays as compressed database blobs (``numpy.save`` format, zlib)."""

from __future__ import annotations

import io
import zlib

import numpy as np


def pack(array: np.ndarray, dtype: str) -> bytes:
    """``array`` cast to ``dtype`` (e.g. float16 for residuals) and compressed."""
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array, dtype=dtype), allow_pickle=False)
    return zlib.compress(buffer.getvalue(), 6)


def unpack(blob: bytes) -> np.ndarray:
    """The array stored by :func:`pack`, as float32."""
    return np.load(io.BytesIO(zlib.decompress(blob)), allow_pickle=False).astype(np.float32)
