"""The chunks libewf itself found corrupt while reading: its checksum-error list.

libewf reads a chunk that fails its checksum as zeros, without an error, and
appends its sectors to the handle's checksum-error list (what ``ewfverify``
prints). pyewf does not bind that list, but the pyewf wheel exports libewf's C
API (``libewf_handle_get_number_of_checksum_errors``,
``libewf_handle_get_checksum_error``), so it is read here through ctypes, with
the ``libewf_handle_t`` pointer of the pyewf object (the first field after
``PyObject_HEAD`` of ``pyewf_handle_t``, J. Metz, libewf ``pyewf/pyewf_handle.h``).
The pointer is read only from pyewf builds whose object layout was checked
(:data:`CHECKED_PYEWF_VERSIONS`): on another layout the confirming call itself
would go through a wrong pointer and could crash the process, so an unchecked
build gives no list (the container then records ``unchecked_chunks``). Even on a
checked build the pointer is trusted only once libewf, called with it, gives back
the media size and sector size the pyewf object gives.

This covers every chunk libewf reads on its own: EWF2 (``.Ex01``) sets, tables
that fail their checksum (libewf falls back on their ``table2`` copy), layouts the
chunk reader of :mod:`ewf_chunks` does not place.
"""

from __future__ import annotations

import ctypes

_OK = 1  # libyal functions return 1 on success, -1 on error

# pyewf builds whose ``pyewf_handle_t`` was checked to hold the libewf handle right
# after ``PyObject_HEAD`` (the release's pyewf/pyewf_handle.h). Add a release here
# only after checking its header.
CHECKED_PYEWF_VERSIONS = frozenset({"20260924"})


class ChecksumErrors:
    """libewf's checksum-error list of one open pyewf handle.

    Raises
    ------
    OSError
        If the list cannot be read from this pyewf build (no exported symbols, or
        a handle pointer libewf does not confirm).
    """

    def __init__(self, handle, module_path: str, pyewf_version: str) -> None:
        if pyewf_version not in CHECKED_PYEWF_VERSIONS:
            raise OSError(f"pyewf {pyewf_version}: its handle layout was not checked, so "
                          f"libewf's checksum errors are not read")
        try:
            lib = ctypes.CDLL(module_path)
            count = lib.libewf_handle_get_number_of_checksum_errors
            get = lib.libewf_handle_get_checksum_error
            media_size = lib.libewf_handle_get_media_size
            sector_size = lib.libewf_handle_get_bytes_per_sector
        except (OSError, AttributeError) as exc:
            raise OSError(f"libewf's checksum errors are not reachable: {exc}") from None
        u32, u64, ptr = ctypes.c_uint32, ctypes.c_uint64, ctypes.c_void_p
        count.argtypes = [ptr, ctypes.POINTER(u32), ptr]
        get.argtypes = [ptr, u32, ctypes.POINTER(u64), ctypes.POINTER(u64), ptr]
        media_size.argtypes = [ptr, ctypes.POINTER(u64), ptr]
        sector_size.argtypes = [ptr, ctypes.POINTER(u32), ptr]
        for function in (count, get, media_size, sector_size):
            function.restype = ctypes.c_int
        self._count, self._get = count, get
        # The field after PyObject_HEAD (object.__basicsize__: 16 bytes, more in a
        # build that traces references).
        self._handle = ptr.from_address(id(handle) + object.__basicsize__).value
        self._owner = handle  # keeps the pyewf object, hence the pointer, alive
        size, sector = u64(), u32()
        if not self._handle or \
                media_size(self._handle, ctypes.byref(size), None) != _OK or \
                size.value != handle.get_media_size() or \
                sector_size(self._handle, ctypes.byref(sector), None) != _OK or \
                sector.value != handle.get_bytes_per_sector():
            raise OSError("the pyewf handle's libewf pointer is not confirmed by libewf")
        self.bytes_per_sector = sector.value
        self._seen = 0
        self._ranges: list[tuple[int, int]] = []

    def byte_ranges(self) -> list[tuple[int, int]]:
        """(media offset, bytes) of every range libewf found corrupt so far."""
        number = ctypes.c_uint32()
        if self._count(self._handle, ctypes.byref(number), None) != _OK:
            raise OSError("libewf cannot count its checksum errors")
        if number.value != self._seen:  # ranges merge, so all are read again
            first, count = ctypes.c_uint64(), ctypes.c_uint64()
            ranges = []
            for index in range(number.value):
                if self._get(self._handle, index, ctypes.byref(first), ctypes.byref(count),
                             None) != _OK:
                    raise OSError(f"libewf cannot give its checksum error {index}")
                ranges.append((first.value * self.bytes_per_sector,
                               count.value * self.bytes_per_sector))
            self._ranges, self._seen = ranges, number.value
        return list(self._ranges)
