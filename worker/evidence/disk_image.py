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
from itertools import chain

import pytsk3

from lensprint.worker.evidence.carving import CARVED_FOLDER, carve_jpegs, jpeg_length
from lensprint.worker.evidence.members import ContainerError, Member, Problem
from lensprint.worker.evidence.sources import (
    ByteSource,
    Slice,
    corrupt_chunks_under,
    prefetch,
    read_into,
)

# TSK's virtual entries: files it makes up ($MBR, $FAT1) and the orphan folder,
# whose listing scans every inode of the file system (deleted files with a name
# are found through their directory entries instead).
_VIRTUAL_TYPES = (pytsk3.TSK_FS_META_TYPE_VIRT, pytsk3.TSK_FS_META_TYPE_VIRT_DIR)
_MAX_DIRECTORY_DEPTH = 256
# NTFS's MFT entries 0-15 are its metadata files ($MFT, $LogFile, $Bitmap, $Extend…).
_NTFS_RESERVED_ENTRIES = 16
# TSK lists a FAT volume label as a file named "<label> (Volume Label Entry)".
_FAT_LABEL = "(Volume Label Entry)"
# Where deleted NTFS files whose parent folder is gone are placed (TSK's name).
_ORPHANS = "$OrphanFiles"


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


# The attributes ``read_random`` reads by default: a file's unnamed data.
_DATA_TYPES = frozenset({int(pytsk3.TSK_FS_ATTR_TYPE_DEFAULT),
                         int(pytsk3.TSK_FS_ATTR_TYPE_NTFS_DATA),
                         int(pytsk3.TSK_FS_ATTR_TYPE_HFS_DATA)})
_NO_BLOCKS = int(pytsk3.TSK_FS_ATTR_RUN_FLAG_SPARSE) | int(pytsk3.TSK_FS_ATTR_RUN_FLAG_FILLER)


# File systems whose allocated files are exactly their runs' blocks: no initialised
# size below the file size (NTFS initsize, exFAT valid data length), no compression;
# ext4's unwritten extents are runs TSK flags, which fall back on TSK.
_PLAIN_FILESYSTEMS = frozenset(int(getattr(pytsk3, f"TSK_FS_TYPE_{name}"))
                               for name in ("FAT12", "FAT16", "FAT32", "EXT2", "EXT3", "EXT4"))
_PLAIN_ATTRIBUTE = int(pytsk3.TSK_FS_ATTR_INUSE) | int(pytsk3.TSK_FS_ATTR_NONRES)


def _volume_spans(runs: list[tuple[int, int, int]], start: int, end: int
                  ) -> list[tuple[int, int]]:
    """The volume byte spans [at, stop) holding a file's bytes [start, end), from its
    runs (byte offset in the file, byte offset in the volume, bytes)."""
    spans = []
    for first, addr, count in runs:
        low, high = max(start, first), min(end, first + count)
        if low < high:
            at = addr + (low - first)
            spans.append((at, at + high - low))
    return spans


class _FileSource:
    """The content of one TSK file.

    ``volume`` holds the file system's bytes, so that the file's data runs (its
    blocks) can be placed in it. An allocated file of a FAT or ext file system
    whose one data attribute is plain runs covering its size is read straight
    from ``volume`` through those runs: the same bytes as TSK's ``read_random``
    (tests compare both), without TSK's two copies of every block. Anything else
    (deleted files, NTFS, flagged runs) is read by TSK.
    """

    def __init__(self, fs: pytsk3.FS_Info, inode: int, size: int, volume: ByteSource,
                 deleted: bool = False, listed: pytsk3.File | None = None) -> None:
        # ``listed``: the file as its directory listing gave it (the walk holds it),
        # so that it is not looked up again by its inode.
        self._file = listed if listed is not None else fs.open_meta(inode=inode)
        self.size = size
        self._volume, self._block = volume, int(fs.info.block_size)
        self._runs: list[tuple[int, int, int]] | None = None
        self._plain: list[tuple[int, int, int]] | None = None
        if not deleted and int(fs.info.ftype) in _PLAIN_FILESYSTEMS:
            self._plain = self._plain_runs()

    def corrupt_between(self, start: int, end: int) -> list[int]:
        """Corrupt media chunks under the blocks holding bytes [start, end).

        Resident content (small NTFS files inside their MFT entry, ext4 inline
        data) has no runs and is not placed: such files are under a kilobyte.
        """
        found: set[int] = set()
        for at, stop in _volume_spans(self._data_runs(), start, end):
            found.update(corrupt_chunks_under(self._volume, at, stop))
        return sorted(found)

    def prefetch_between(self, start: int, end: int) -> None:
        """Announce the blocks holding bytes [start, end) (see :func:`prefetch`)."""
        runs = self._plain if self._plain is not None else self._data_runs()
        for at, stop in _volume_spans(runs, start, end):
            prefetch(self._volume, at, stop)

    def _data_attributes(self) -> list[tuple[int, int, list[tuple[int, int, int, int]]]]:
        """(flags, size, runs) of each unnamed data attribute; a run is (byte offset
        in the file, byte offset in the file system, bytes, run flags)."""
        block, found = self._block, []
        try:
            for attribute in self._file:
                if int(attribute.info.type) not in _DATA_TYPES or attribute.info.name:
                    continue
                found.append((int(attribute.info.flags), int(attribute.info.size),
                              [(int(run.offset) * block, int(run.addr) * block,
                                int(run.len) * block, int(run.flags)) for run in attribute]))
        except (OSError, RuntimeError):
            pass  # runs TSK cannot list: the content's reads fail on their own
        return found

    def _data_runs(self) -> list[tuple[int, int, int]]:
        """(byte offset in the file, byte offset in the file system, bytes) per run."""
        if self._runs is None and self._plain is not None:
            self._runs = self._plain  # the same runs, already listed
        if self._runs is None:
            self._runs = [(first, addr, count) for _, _, runs in self._data_attributes()
                          for first, addr, count, flags in runs if not flags & _NO_BLOCKS]
        return self._runs

    def _plain_runs(self) -> list[tuple[int, int, int]] | None:
        """The runs when they are the file's bytes in order, else None (read by TSK)."""
        attributes = self._data_attributes()
        if len(attributes) != 1:
            return None
        flags, size, runs = attributes[0]
        if flags != _PLAIN_ATTRIBUTE or size != self.size:
            return None
        covered = 0
        for first, addr, count, run_flags in runs:
            if run_flags or first != covered or addr + count > self._volume.size:
                return None
            covered += count
        return [(first, addr, count) for first, addr, count, _ in runs] \
            if covered >= self.size else None

    def read_at(self, offset: int, length: int) -> bytes:
        length = max(0, min(length, self.size - offset))
        if not length:
            return b""
        if self._plain is not None:
            return self._read_runs(offset, offset + length)
        try:
            return self._file.read_random(offset, length)
        except OSError as exc:
            raise OSError(f"TSK cannot read at {offset}: {exc}") from None

    def read_into(self, offset: int, buffer: memoryview) -> int:
        """:func:`read_into` for the file: plain runs are read into ``buffer`` from
        the volume, anything else through TSK."""
        length = max(0, min(len(buffer), self.size - offset))
        if not length or self._plain is None:
            data = self.read_at(offset, length) if length else b""
            buffer[:len(data)] = data
            return len(data)
        done = 0
        for at, stop in _volume_spans(self._plain, offset, offset + length):
            count = read_into(self._volume, at, buffer[done:done + stop - at])
            done += count
            if count < stop - at:
                break
        return done

    def _read_runs(self, start: int, end: int) -> bytes:
        parts = [self._volume.read_at(at, stop - at)
                 for at, stop in _volume_spans(self._plain, start, end)]
        return parts[0] if len(parts) == 1 else b"".join(parts)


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
        self._unlinked_cache: dict[int, dict[tuple[tuple[int, int], str], list[int]]] = {}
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

    def _volume_of(self, fs: pytsk3.FS_Info) -> ByteSource:
        """The bytes of the partition ``fs`` is in."""
        return next(self._volumes[prefix] for prefix, known, _ in self.filesystems
                    if known is fs)

    def walk(self) -> Iterator[Member | Problem]:
        for prefix, fs, problem in self.filesystems:
            if fs is None:
                yield problem
            else:
                yield from self._walk_fs(prefix, fs)

    def _walk_fs(self, prefix: str, fs: pytsk3.FS_Info) -> Iterator[Member | Problem]:
        claimed = bytearray((int(fs.info.block_count) + 7) // 8) if self._carve else None
        folders: dict[tuple[int, int], str] = {}
        files: set[int] = set()
        items = self._walk_files(prefix, fs, folders, files)
        if _is_ntfs(fs):
            items = chain(items, self._unlinked_members(prefix, fs, folders, files))
        for item in items:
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

    def _unlinked_members(self, prefix: str, fs: pytsk3.FS_Info,
                          folders: dict[tuple[int, int], str],
                          files: set[int]) -> Iterator[Member]:
        """Deleted NTFS files that no directory index lists any more.

        Deleting a file on NTFS removes its entry from the folder's $I30 index; the
        name may survive in the index slack, but without its MFT reference (the
        entries that move up overwrite it), so TSK lists it with no metadata. The
        MFT entry itself keeps its $FILE_NAME (name, parent) and $DATA until reused
        (Carrier 2005, ch. 12–13; what ntfsundelete reads), so the entries are read
        here: each unallocated file entry not already found, under its parent's path
        when the parent is a walked folder of the same sequence number, else under
        ``$OrphanFiles``.
        """
        for (parent, name), entries in sorted(self._unlinked(fs).items(),
                                              key=lambda pair: pair[0][1]):
            folder = folders.get(parent)
            where = folder if folder is not None else _join(prefix, _ORPHANS)
            for inode in entries:
                if inode in files:
                    continue
                yield self._deleted_entry(fs, _join(where, name), inode)

    def _unlinked(self, fs: pytsk3.FS_Info) -> dict[tuple[tuple[int, int], str], list[int]]:
        """((parent entry, its sequence), name) → unallocated MFT file entries (cached)."""
        key = id(fs)
        if key not in self._unlinked_cache:
            self._unlinked_cache[key] = _ntfs_unlinked_entries(fs)
        return self._unlinked_cache[key]

    def _walk_files(self, prefix: str, fs: pytsk3.FS_Info,
                    walked_folders: dict[tuple[int, int], str],
                    files: set[int]) -> Iterator[Member | Problem]:
        """The directory tree from the root; fills ``walked_folders`` ((entry,
        sequence) → path of each live folder) and ``files`` (file entries found)."""
        root = fs.info.root_inum
        ntfs = _is_ntfs(fs)
        volume = self._volume_of(fs)
        seen = {root}
        walked_folders[(int(root), int(fs.open_meta(inode=root).info.meta.seq))] = prefix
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
                        if not deleted:
                            walked_folders[(int(meta.addr), int(meta.seq))] = path
                elif meta.type == pytsk3.TSK_FS_META_TYPE_REG:
                    files.add(int(meta.addr))
                    yield _member(fs, path, meta, deleted, volume, entry)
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
        ntfs = _is_ntfs(fs)
        if ntfs and len(names) == 2 and names[0] == _ORPHANS:
            return [self._deleted_entry(fs, inner_path, inode)
                    for (_, name), entries in self._unlinked(fs).items()
                    if name == names[1] for inode in entries]
        # Each step keeps every directory of that name: deleted folders may share
        # a name with a live one.
        level: list[tuple[int, bool]] = [(fs.info.root_inum, False)]
        found: list[Member] = []
        for depth, name in enumerate(names):
            last = depth == len(names) - 1
            next_level = []
            for inode, parent_deleted in level:
                if last and ntfs:  # a deleted file its folder's index no longer lists
                    found += self._unlinked_in(fs, inode, name, inner_path)
                try:
                    entries = [e for e in fs.open_dir(inode=inode)
                               if e.info.meta is not None and _name(e) == name]
                except (OSError, RuntimeError):
                    continue
                for entry in entries:
                    meta, deleted = entry.info.meta, parent_deleted or _is_deleted(entry)
                    if last and meta.type == pytsk3.TSK_FS_META_TYPE_REG:
                        found.append(_member(fs, inner_path, meta, deleted, self._volume_of(fs)))
                    elif not last and meta.type == pytsk3.TSK_FS_META_TYPE_DIR:
                        next_level.append((meta.addr, deleted))
            level = next_level
        unique = {(m.inode, m.deleted): m for m in found}  # listed and unlinked alike
        return sorted(unique.values(), key=lambda m: m.deleted)

    def _unlinked_in(self, fs: pytsk3.FS_Info, folder: int, name: str,
                     inner_path: str) -> list[Member]:
        try:
            sequence = int(fs.open_meta(inode=folder).info.meta.seq)
        except (OSError, RuntimeError):
            return []
        return [self._deleted_entry(fs, inner_path, inode)
                for inode in self._unlinked(fs).get(((int(folder), sequence), name), [])]

    def _deleted_entry(self, fs: pytsk3.FS_Info, inner_path: str, inode: int) -> Member:
        return _member(fs, inner_path, fs.open_meta(inode=inode).info.meta, True,
                       self._volume_of(fs))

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


def _member(fs: pytsk3.FS_Info, path: str, meta, deleted: bool, volume: ByteSource,
            listed: pytsk3.File | None = None) -> Member:
    """``listed``: the allocated file's entry from its directory's listing (a deleted
    entry is always re-opened by its inode, as its metadata may have been reused)."""
    inode, size = int(meta.addr), int(meta.size)
    listed = None if deleted else listed
    return Member(path, size, lambda: _FileSource(fs, inode, size, volume, deleted, listed),
                  deleted, inode)


def _is_ntfs(fs: pytsk3.FS_Info) -> bool:
    return bool(int(fs.info.ftype) & int(pytsk3.TSK_FS_TYPE_NTFS_DETECT))


def _join(folder: str, name: str) -> str:
    return f"{folder}/{name}" if folder else name


def _ntfs_unlinked_entries(fs: pytsk3.FS_Info) -> dict[tuple[tuple[int, int], str], list[int]]:
    """Every unallocated file entry of the MFT, by (parent reference, name).

    The name is the entry's $FILE_NAME attribute (its long name: the DOS 8.3 one,
    namespace 2, only when there is no other), whose first 8 bytes are the parent
    folder's reference (48-bit entry, 16-bit sequence number).
    """
    found: dict[tuple[tuple[int, int], str], list[int]] = {}
    for inode in range(_NTFS_RESERVED_ENTRIES, int(fs.info.last_inum) + 1):
        try:
            entry = fs.open_meta(inode=inode)
        except (OSError, RuntimeError):
            continue  # never used, or unreadable
        meta = entry.info.meta
        if meta is None or meta.type != pytsk3.TSK_FS_META_TYPE_REG or \
                not meta.flags & pytsk3.TSK_FS_META_FLAG_UNALLOC:
            continue
        names = []
        try:
            for attribute in entry:
                if attribute.info.type == pytsk3.TSK_FS_ATTR_TYPE_NTFS_FNAME:
                    value = entry.read_random(0, attribute.info.size, attribute.info.type,
                                              attribute.info.id)
                    if len(value) >= 66 and len(value) >= 66 + 2 * value[64]:
                        names.append((value[65] == 2, value))
        except (OSError, RuntimeError):
            continue
        if not names:
            continue
        value = min(names, key=lambda pair: pair[0])[1]
        parent = (int.from_bytes(value[:6], "little"), int.from_bytes(value[6:8], "little"))
        name = value[66:66 + 2 * value[64]].decode("utf-16-le", "replace")
        found.setdefault((parent, name), []).append(inode)
    return found


def _tsk_reason(exc: BaseException) -> str:
    # pytsk3 prefixes its own source location; the libtsk text after it is the reason.
    text = str(exc)
    return text.split("error: ", 1)[-1].strip() or text


_VS_NAMES = {
    int(pytsk3.TSK_VS_TYPE_DOS): "dos", int(pytsk3.TSK_VS_TYPE_GPT): "gpt",
    int(pytsk3.TSK_VS_TYPE_BSD): "bsd", int(pytsk3.TSK_VS_TYPE_MAC): "mac",
    int(pytsk3.TSK_VS_TYPE_SUN): "sun",
}
