"""What walking a container yields: members (files inside) and problems (with reasons)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Protocol

from lensprint.worker.evidence.sources import ByteSource


class ContainerError(Exception):
    """A container (or a part of one) that cannot be read; ``code`` is the stable reason."""

    def __init__(self, message: str, code: str) -> None:
        super().__init__(message)
        self.code = code


# The reasons `opening.open_media` gives: the container file itself could not be
# opened, so no container record exists; the report lists these beside the containers.
OPEN_MEDIA_CODES = frozenset({"ewf_segments_unreadable", "ewf_incomplete", "ewf_open_failed",
                              "open_failed"})


@dataclass(frozen=True)
class Member:
    """A file inside a container.

    Attributes
    ----------
    inner_path : str
        Its path inside the container (``p1/DCIM/IMG_0001.JPG``; no partition part
        for an archive or an unpartitioned image).
    size : int
        Bytes, as the file system or archive records them.
    deleted : bool
        Found through an unallocated directory entry or inode (TSK's UNALLOC flags).
    inode : int or None
        The inode, MFT entry or FAT directory-entry address TSK gives (None in archives).
    open : callable
        Returns a :class:`ByteSource` of its content.
    carved : bool
        Carved from space no file claims (``<partition>/$carved/<byte offset>.jpg``).
    """

    inner_path: str
    size: int
    open: Callable[[], ByteSource]
    deleted: bool = False
    inode: int | None = None
    carved: bool = False


@dataclass(frozen=True)
class Problem:
    """A part of a container that could not be walked or read, and why."""

    inner_path: str
    code: str
    message: str


class Container(Protocol):
    """A walkable container: a disk image or an archive."""

    kind: str

    def walk(self) -> Iterator[Member | Problem]:
        """Every file inside, one at a time, with problems in between."""

    def candidates(self, inner_path: str) -> list[Member]:
        """The members at ``inner_path`` (several when deleted entries share a name)."""
