"""Recognising containers by their first bytes, never by their names.

Signatures: EWF-E01 segment header (libewf's "Expert Witness Compression Format"
documentation, J. Metz), ZIP local header / end record (PKWARE APPNOTE 4.3.7),
POSIX ustar magic at offset 257, and the on-disk markers of the volume systems and
file systems The Sleuth Kit reads (MBR/boot-sector 0x55AA, GPT "EFI PART", ext
superblock magic, HFS+/APFS/NTFS/exFAT identifiers).
"""

from __future__ import annotations

import struct

HEAD_BYTES = 4096  # enough for every signature below (ext's magic sits at 1080)

EWF = "ewf"
ZIP = "zip"
TAR = "tar"
DISK = "disk"
ARCHIVES = frozenset({ZIP, TAR})

_EWF_MAGIC = b"EVF\x09\x0d\x0a\xff\x00"


def container_kind(head: bytes) -> str | None:
    """``"ewf"``, ``"zip"``, ``"tar"``, ``"disk"`` (raw volume or file system) or None."""
    if head.startswith(_EWF_MAGIC):
        return EWF
    if head.startswith((b"PK\x03\x04", b"PK\x05\x06")):
        return ZIP
    if head[257:262] == b"ustar":
        return TAR
    if disk_signature(head) is not None:
        return DISK
    return None


def ewf_segment_number(head: bytes) -> int | None:
    """The segment number of an EWF segment file (1 for ``.E01``), from its header."""
    if not head.startswith(_EWF_MAGIC) or len(head) < 11:
        return None
    return struct.unpack_from("<H", head, 9)[0]


def disk_signature(head: bytes) -> str | None:
    """Which disk structure the head shows, or None; ``"boot_sector"`` is the weak one.

    The 0x55AA boot signature alone is two bytes that a random file has at offset
    510 once in 65,536 files: callers treat it as a candidate, not a certainty.
    """
    if head[512:520] == b"EFI PART":
        return "gpt"
    if head[3:11] in (b"NTFS    ", b"EXFAT   "):
        return head[3:8].decode().strip().lower()
    if len(head) >= 1082 and head[1080:1082] == b"\x53\xef":
        return "ext"
    if head[1024:1026] in (b"H+", b"HX"):
        return "hfs"
    if head[32:36] == b"NXSB":
        return "apfs"
    if head[510:512] == b"\x55\xaa":
        return "boot_sector"
    return None
