"""Disk images through The Sleuth Kit (pytsk3): every partition, every file, deleted ones too.

Volumes are listed with TSK's volume system (DOS/MBR, GPT, BSD, Mac, Sun); an
image without a partition table is opened as one file system. Directory entries
whose name or metadata is unallocated (TSK_FS_NAME_FLAG_UNALLOC,
TSK_FS_META_FLAG_UNALLOC) are deleted files; their content is read through the
metadata TSK still has (``read_random``), as Carrier, *File System Forensic
Analysis* (2005), ch. 8–10 describes for FAT, NTFS and ext. dfVFS's listings skip
such entries, hence TSK directly.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytsk3

from lensprint.worker.evidence.carving import CARVED_FOLDER, carve_jpegs, jpeg_length
from lensprint.worker.evidence.members import ContainerError, Member, Problem
from lensprint.worker.evidence.sources import ByteSource, Slice

# TSK's virtual entries: files it makes up ($MBR, $FAT1) and the orphan folder,
# whose listing scans every inode of the file system (deleted files with a name
# are found through their directory entries instead).
_VIRTUAL_TYPES = (pytsk3.TSK_FS_META_TYPE_VIRT, pytsk3.TSK_FS_META_TYPE_VIRT_DIR)
_MAX_DIRECTORY_DEPTH = 256
# NTFS's MFT entries 0-15 are its metadata files ($MFT, $LogFile, $Bitmap, $Extend…).
_NTFS_RESERVED_ENTRIES = 16
# TSK lists a FAT volume label as a file named "<label> (Volume Label Entry)".
_FAT_LABEL = "(Volume Label Entry)"


class _TskImage(pytsk3.Img_Info):
    """A :class:`ByteSource` presented to TSK as an image (TSK_IMG_TYPE_EXTERNAL)."""

    def __init__(self, source: ByteSource) -> None:
        self._source = source
        super().__init__(url="", type=pytsk3.TSK_IMG_TYPE_EXTERNAL)

    def read(self, offset: int, size: int) -> bytes:
        return self._source.read_at(offset, size)

    def get_size(self) -> int:
        return self._source.size

    def close(self) -> None:  # the source belongs to the caller
        pass


class _FileSource:
    """The content of one TSK file, read with ``read_random``."""

    def __init__(self, fs: pytsk3.FS_Info, inode: int, size: int) -> None:
        self._file = fs.open_meta(inode=inode)
        self.size = size

    def read_at(self, offset: int, length: int) -> bytes:
        length = max(0, min(length, self.size - offset))
        if not length:
            return b""
        try:
            return self._file.read_random(offset, length)
        except OSError as exc:
            raise OSError(f"TSK cannot read at {offset}: {exc}") from None


def _name(entry) -> str:
    return entry.info.name.name.decode("utf-8", "replace")


def _is_deleted(entry) -> bool:
    meta = entry.info.meta
    return bool(entry.info.name.flags & pytsk3.TSK_FS_NAME_FLAG_UNALLOC) or \
        (meta is not None and bool(meta.flags & pytsk3.TSK_FS_META_FLAG_UNALLOC))


class DiskImage:
    """A raw or EWF disk image's volumes and file systems, opened read-only."""

    kind = "disk"

    def __init__(self, source: ByteSource, *, carve: bool = False) -> None:
        self._image = _TskImage(source)
        self._carve = carve
        self.volume_system: str | None = None
        # (partition prefix, file system or None, problem if None)
        self.filesystems: list[tuple[str, pytsk3.FS_Info | None, Problem | None]] = []
        # partition prefix → its bytes (for carving and carved files)
        self._volumes: dict[str, ByteSource] = {}
        try:
            volumes = pytsk3.Volume_Info(self._image)
        except OSError:
            volumes = None
        if volumes is None:
            self._volumes[""] = source
            try:
                self.filesystems.append(("", pytsk3.FS_Info(self._image, offset=0), None))
            except OSError as exc:
                raise ContainerError(f"no partition table and no file system TSK reads: "
                                     f"{_tsk_reason(exc)}", "unknown_filesystem") from None
            return
        self.volume_system = _VS_NAMES.get(int(volumes.info.vstype), str(volumes.info.vstype))
        number = 0
        for part in volumes:
            if not part.flags & pytsk3.TSK_VS_PART_FLAG_ALLOC:
                continue  # tables, gaps between partitions
            number += 1
            prefix = f"p{number}"
            desc = part.desc.decode("utf-8", "replace")
            self._volumes[prefix] = Slice(source, part.start * volumes.info.block_size,
                                          part.len * volumes.info.block_size)
            try:
                fs = pytsk3.FS_Info(self._image, offset=part.start * volumes.info.block_size)
            except OSError as exc:
                self.filesystems.append((prefix, None, Problem(
                    prefix, "unknown_filesystem",
                    f"partition {number} ({desc}, {part.len} sectors at {part.start}): "
                    f"no file system TSK reads: {_tsk_reason(exc)}")))
            else:
                self.filesystems.append((prefix, fs, None))
        if number == 0:
            raise ContainerError(f"{self.volume_system} partition table with no partition",
                                 "no_partition")

    def walk(self) -> Iterator[Member | Problem]:
        for prefix, fs, problem in self.filesystems:
            if fs is None:
                yield problem
            else:
                yield from self._walk_fs(prefix, fs)

    def _walk_fs(self, prefix: str, fs: pytsk3.FS_Info) -> Iterator[Member | Problem]:
        claimed = bytearray((int(fs.info.block_count) + 7) // 8) if self._carve else None
        for item in self._walk_files(prefix, fs):
            if claimed is not None and isinstance(item, Member):
                _claim_blocks(fs, item.inode, claimed)
            yield item
        if claimed is not None:
            yield from self._carved(prefix, fs, claimed)

    def _carved(self, prefix: str, fs: pytsk3.FS_Info,
                claimed: bytearray) -> Iterator[Member | Problem]:
        def is_claimed(block: int) -> bool:
            return block >= len(claimed) * 8 or bool(claimed[block >> 3] & (1 << (block & 7)))

        volume = self._volumes[prefix]
        try:
            for offset, length in carve_jpegs(volume, int(fs.info.block_size), is_claimed):
                yield _carved_member(volume, prefix, offset, length)
        except OSError as exc:
            yield Problem(prefix, "carving_failed", f"unallocated space unreadable: {exc}")

    def _walk_files(self, prefix: str, fs: pytsk3.FS_Info) -> Iterator[Member | Problem]:
        root = fs.info.root_inum
        ntfs = bool(int(fs.info.ftype) & int(pytsk3.TSK_FS_TYPE_NTFS_DETECT))
        seen = {root}
        stack: list[tuple[str, int, bool, int]] = [(prefix, root, False, 0)]
        while stack:
            folder, inode, folder_deleted, depth = stack.pop()
            try:
                entries = sorted(((_name(e), e) for e in fs.open_dir(inode=inode)
                                  if e.info.meta is not None),
                                 key=lambda pair: pair[0])
            except (OSError, RuntimeError) as exc:
                yield Problem(folder, "unreadable_directory",
                              f"cannot list directory (inode {inode}): {_tsk_reason(exc)}")
                continue
            folders = []
            for name, entry in entries:
                if name in (".", "..") or (inode == root and name == "$OrphanFiles") or \
                        name.endswith(_FAT_LABEL):
                    continue
                meta = entry.info.meta
                if ntfs and meta.addr < _NTFS_RESERVED_ENTRIES:
                    continue  # $MFT, $LogFile, $Extend…: the file system's own records
                path = f"{folder}/{name}" if folder else name
                deleted = folder_deleted or _is_deleted(entry)
                if meta.type == pytsk3.TSK_FS_META_TYPE_DIR:
                    if meta.addr in seen:
                        if not deleted:  # a deleted entry may name a reused inode
                            yield Problem(path, "directory_loop",
                                          f"directory inode {meta.addr} already walked")
                    elif depth + 1 > _MAX_DIRECTORY_DEPTH:
                        yield Problem(path, "directory_too_deep",
                                      f"more than {_MAX_DIRECTORY_DEPTH} nested directories")
                    else:
                        seen.add(meta.addr)
                        folders.append((path, meta.addr, deleted, depth + 1))
                elif meta.type == pytsk3.TSK_FS_META_TYPE_REG:
                    yield _member(fs, path, meta, deleted)
                # other types: links, devices, sockets, TSK's virtual files
            stack.extend(reversed(folders))  # walked in name order

    def candidates(self, inner_path: str) -> list[Member]:
        """Files at ``inner_path``, allocated first, then deleted entries of that name."""
        parts = inner_path.split("/")
        filesystems = {prefix: fs for prefix, fs, _ in self.filesystems if fs is not None}
        prefix = parts[0] if self.volume_system is not None else ""
        fs = filesystems.get(prefix)
        if fs is None:
            return []
        names = parts[1:] if self.volume_system is not None else parts
        if len(names) == 2 and names[0] == CARVED_FOLDER:
            return self._carved_at(prefix, names[1])
        # Each step keeps every directory of that name: deleted folders may share
        # a name with a live one.
        level: list[tuple[int, bool]] = [(fs.info.root_inum, False)]
        found: list[Member] = []
        for depth, name in enumerate(names):
            last = depth == len(names) - 1
            next_level = []
            for inode, parent_deleted in level:
                try:
                    entries = [e for e in fs.open_dir(inode=inode)
                               if e.info.meta is not None and _name(e) == name]
                except (OSError, RuntimeError):
                    continue
                for entry in entries:
                    meta, deleted = entry.info.meta, parent_deleted or _is_deleted(entry)
                    if last and meta.type == pytsk3.TSK_FS_META_TYPE_REG:
                        found.append(_member(fs, inner_path, meta, deleted))
                    elif not last and meta.type == pytsk3.TSK_FS_META_TYPE_DIR:
                        next_level.append((meta.addr, deleted))
            level = next_level
        return sorted(found, key=lambda m: m.deleted)


    def _carved_at(self, prefix: str, name: str) -> list[Member]:
        stem = name.removesuffix(".jpg")
        if not stem.isdigit():
            return []
        volume = self._volumes[prefix]
        length = jpeg_length(volume, int(stem))
        return [_carved_member(volume, prefix, int(stem), length)] if length else []


def _carved_name(prefix: str, offset: int) -> str:
    # The byte offset in its partition names a carved file (it has no name).
    return f"{prefix}/{CARVED_FOLDER}/{offset}.jpg" if prefix else \
        f"{CARVED_FOLDER}/{offset}.jpg"


def _carved_member(volume: ByteSource, prefix: str, offset: int, length: int) -> Member:
    return Member(_carved_name(prefix, offset), length,
                  lambda: Slice(volume, offset, length), carved=True)


def _claim_blocks(fs: pytsk3.FS_Info, inode: int, claimed: bytearray) -> None:
    try:
        attributes = list(fs.open_meta(inode=inode))
    except (OSError, RuntimeError):
        return
    for attribute in attributes:
        try:
            runs = [(int(run.addr), int(run.len)) for run in attribute]
        except (OSError, RuntimeError):
            continue
        for start, count in runs:
            for block in range(start, min(start + count, len(claimed) * 8)):
                claimed[block >> 3] |= 1 << (block & 7)


def _member(fs: pytsk3.FS_Info, path: str, meta, deleted: bool) -> Member:
    inode, size = int(meta.addr), int(meta.size)
    return Member(path, size, lambda: _FileSource(fs, inode, size), deleted, inode)


def _tsk_reason(exc: BaseException) -> str:
    # pytsk3 prefixes its own source location; the libtsk text after it is the reason.
    text = str(exc)
    return text.split("error: ", 1)[-1].strip() or text


_VS_NAMES = {
    int(pytsk3.TSK_VS_TYPE_DOS): "dos", int(pytsk3.TSK_VS_TYPE_GPT): "gpt",
    int(pytsk3.TSK_VS_TYPE_BSD): "bsd", int(pytsk3.TSK_VS_TYPE_MAC): "mac",
    int(pytsk3.TSK_VS_TYPE_SUN): "sun",
}
