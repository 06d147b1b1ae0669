"""Opening a container by content: an EWF set, a raw/split raw image, a ZIP or a TAR."""

from __future__ import annotations

import os

from lensprint.worker.evidence import sniff
from lensprint.worker.evidence.archives import TarArchive, ZipArchive
from lensprint.worker.evidence.disk_image import DiskImage
from lensprint.worker.evidence.members import Container, ContainerError
from lensprint.worker.evidence.sources import (
    ByteSource,
    EwfIncompleteError,
    EwfMedia,
    HostFiles,
    split_raw_segments,
)


def ewf_segments(path: str) -> list[str]:
    """The segment files of the EWF set whose first segment is ``path`` (libewf's glob)."""
    import pyewf

    try:
        return list(pyewf.glob(path))
    except OSError as exc:
        raise ContainerError(f"cannot list the EWF segments of {path}: {exc}",
                             "ewf_segments_unreadable") from None


def open_media(path: str, kind: str, *,
               read_ahead: bool = False) -> tuple[ByteSource, list[str]]:
    """The byte stream a host container file holds, and the files it spans.

    ``read_ahead``: an EWF set's chunks are inflated ahead of each read on a worker
    thread (for a walk of the whole image, see :class:`EwfMedia`).

    Raises
    ------
    ContainerError
        ``ewf_open_failed`` (truncated or missing segment, bad header) or
        ``open_failed`` (the file cannot be opened read-only).
    """
    if kind == sniff.EWF:
        segments = ewf_segments(path)
        try:
            return EwfMedia(segments, read_ahead=read_ahead), segments
        except EwfIncompleteError as exc:
            raise ContainerError(f"{', '.join(map(os.path.basename, segments))}: {exc}",
                                 "ewf_incomplete") from None
        except OSError as exc:
            raise ContainerError(f"libewf cannot open {', '.join(map(os.path.basename, segments))}"
                                 f": {exc}", "ewf_open_failed") from None
    segments = split_raw_segments(path) if kind == sniff.DISK else [path]
    try:
        return HostFiles(segments), segments
    except OSError as exc:
        raise ContainerError(f"cannot open {path} read-only: {exc.strerror}",
                             "open_failed") from None


def open_container(source: ByteSource, kind: str, *, carve: bool = False) -> Container:
    """The container of ``kind`` in ``source`` (an EWF's media stream is a disk).

    ``carve`` makes a disk image's walk carve JPEGs from space no file claims.

    Raises
    ------
    ContainerError
        With the reason the content cannot be walked.
    """
    if kind == sniff.ZIP:
        return ZipArchive(source)
    if kind == sniff.TAR:
        return TarArchive(source)
    if kind in (sniff.DISK, sniff.EWF):
        try:
            return DiskImage(source, carve=carve)
        except OSError as exc:  # a read error of the media while TSK probes it
            raise ContainerError(f"cannot read the image: {exc}", "read_failed") from None
    raise ContainerError(f"not a container: {kind}", "not_a_container")
