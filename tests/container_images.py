"""Forensic test media built with the real tools: FAT16 (mkfs.fat, mtools), ext4
(mke2fs -d, debugfs), NTFS (mkntfs, ntfscp, wimlib-imagex), an MBR disk with two
partitions (sfdisk), EWF sets (ewfacquire) and ZIP archives, each with simulated
JPEGs in DCIM/ and one of them deleted.

The tools come from Debian's dosfstools, mtools, e2fsprogs, fdisk, ewf-tools, ntfs-3g
and wimtools (installed by .ci/run); a test whose tool is missing skips with the reason.
"""

from __future__ import annotations

import hashlib
import shutil
import struct
import subprocess
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from evidence_folder import synthetic_jpeg

SECTOR = 512


def require(*tools: str) -> None:
    """Skip the calling test when a command-line tool it needs is not installed."""
    missing = [tool for tool in tools if shutil.which(tool) is None]
    if missing:
        pytest.skip(f"needs {', '.join(missing)} (Debian: dosfstools, mtools, e2fsprogs, "
                    "fdisk, ewf-tools, ntfs-3g, wimtools; .ci/run installs them)")


def _run(*command: str | Path) -> None:
    subprocess.run([str(c) for c in command], check=True, capture_output=True)


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@dataclass
class Volume:
    """A file-system image and what is in it (inner path → bytes)."""

    image: Path
    live: dict[str, bytes] = field(default_factory=dict)
    deleted: dict[str, bytes] = field(default_factory=dict)


def _blank(path: Path, size_mib: int) -> None:
    with open(path, "wb") as handle:  # sparse
        handle.truncate(size_mib << 20)


def _copy_in(image: Path, files: dict[str, bytes], command) -> None:
    """Stage each file on disk and copy it into ``image`` with ``command(staged, name)``."""
    staging = image.with_suffix(".files")
    staging.mkdir()
    for name, data in files.items():
        (staging / name).write_bytes(data)
        _run(*command(staging / name, name))
    shutil.rmtree(staging)


def photos(seed: int, names: list[str], size: tuple[int, int] = (320, 240)) -> dict[str, bytes]:
    rng = np.random.default_rng(seed)
    return {name: synthetic_jpeg(rng, *size) for name in names}


def fat16(path: Path, files: dict[str, bytes], delete: list[str], size_mib: int = 16) -> Volume:
    """A FAT16 image with ``files`` in DCIM/; ``delete`` removed with mdel afterwards.

    FAT keeps a deleted file's first cluster and size in its directory entry (the
    first name byte becomes 0xE5, which TSK shows as ``_``), so a contiguous file is
    recoverable as long as its clusters were not reused.
    """
    require("mkfs.fat", "mmd", "mcopy", "mdel")
    _blank(path, size_mib)
    _run("mkfs.fat", "-F", "16", "-n", "CARD", path)
    _run("mmd", "-i", path, "::DCIM")
    _copy_in(path, files, lambda staged, name: ("mcopy", "-i", path, staged, f"::DCIM/{name}"))
    for name in delete:
        _run("mdel", "-i", path, f"::DCIM/{name}")
    volume = Volume(path)
    for name, data in files.items():
        if name in delete:
            volume.deleted[f"DCIM/_{name[1:]}"] = data
        else:
            volume.live[f"DCIM/{name}"] = data
    return volume


def ext4(path: Path, files: dict[str, bytes], delete: list[str], size_mib: int = 8) -> Volume:
    """An ext4 image made from a folder (mke2fs -d); ``delete`` removed with debugfs rm."""
    require("mke2fs", "debugfs")
    root = path.with_suffix(".root")
    (root / "DCIM").mkdir(parents=True)
    for name, data in files.items():
        (root / "DCIM" / name).write_bytes(data)
    _run("mke2fs", "-q", "-F", "-t", "ext4", "-d", root, path, f"{size_mib}M")
    shutil.rmtree(root)
    for name in delete:
        _run("debugfs", "-w", "-R", f"rm /DCIM/{name}", path)
    volume = Volume(path)
    for name, data in files.items():
        (volume.deleted if name in delete else volume.live)[f"DCIM/{name}"] = data
    return volume


def mbr_disk(path: Path, volumes: list[tuple[Path, str]]) -> None:
    """An MBR disk (sfdisk) whose partitions hold the given images (type ids in hex)."""
    require("sfdisk")
    start, layout = 2048, ["label: dos"]
    for image, type_id in volumes:
        sectors = -(-image.stat().st_size // SECTOR)
        layout.append(f"start={start}, size={sectors}, type={type_id}")
        start += sectors + 2048 - sectors % 2048
    with open(path, "wb") as handle:
        handle.truncate((start + 2048) * SECTOR)
    subprocess.run(["sfdisk", "-q", str(path)], input="\n".join(layout) + "\n", text=True,
                   check=True, capture_output=True)
    start = 2048
    with open(path, "r+b") as disk:
        for image, _ in volumes:
            disk.seek(start * SECTOR)
            disk.write(image.read_bytes())
            sectors = -(-image.stat().st_size // SECTOR)
            start += sectors + 2048 - sectors % 2048


def ewf(source: Path, target: Path, *, segment_bytes: int | None = None,
        compression: str = "deflate:fast", ewf_format: str | None = None) -> list[Path]:
    """``source`` acquired as an EWF set at ``target`` (no suffix) with case metadata.

    ``ewf_format``: ewfacquire's ``-f`` (encase1 … encase6, ftk, smart, linen6, ewfx);
    its default (encase6) when None.
    """
    require("ewfacquire")
    command = ["ewfacquire", "-u", "-q", "-c", compression, "-d", "sha1", "-C", "CASE-16",
               "-E", "EV-7", "-e", "Test Examiner", "-D", "SD card of the suspect",
               "-N", "built by the test", "-t", str(target)]
    if segment_bytes:
        command += ["-S", str(segment_bytes)]
    if ewf_format:
        command += ["-f", ewf_format]
    subprocess.run([*command, str(source)], check=True, capture_output=True)
    return sorted(target.parent.glob(target.name + ".[EeSs][0-9A-Za-z][0-9A-Za-z]"))


def zip_of(path: Path, files: dict[str, bytes], stored: bool = False) -> None:
    method = zipfile.ZIP_STORED if stored else zipfile.ZIP_DEFLATED
    with zipfile.ZipFile(path, "w", method) as archive:
        for name, data in files.items():
            archive.writestr(name, data)


@dataclass
class CardSet:
    """An SD card as a raw MBR disk with a FAT16 and an ext4 partition."""

    disk: Path
    partitions: dict[str, Volume]

    def expected(self, container: Path) -> tuple[dict[str, bytes], dict[str, bytes]]:
        """(live, deleted) evidence paths inside ``container`` → bytes."""
        live, deleted = {}, {}
        for prefix, volume in self.partitions.items():
            live.update({f"{container}!/{prefix}/{p}": d for p, d in volume.live.items()})
            deleted.update({f"{container}!/{prefix}/{p}": d for p, d in volume.deleted.items()})
        return live, deleted


def sd_card(folder: Path, seed: int = 5) -> CardSet:
    """The partitioned card: p1 FAT16 (IMG_0001 deleted), p2 ext4 (IMG_0004 deleted)."""
    folder.mkdir(parents=True, exist_ok=True)
    fat = fat16(folder / "p1.fat", photos(seed, ["IMG_0000.JPG", "IMG_0001.JPG",
                                                  "IMG_0002.JPG"]), ["IMG_0001.JPG"])
    ext = ext4(folder / "p2.ext4", photos(seed + 1, ["IMG_0003.JPG", "IMG_0004.JPG",
                                                      "IMG_0005.JPG"]), ["IMG_0004.JPG"])
    disk = folder / "card.dd"
    mbr_disk(disk, [(fat.image, "6"), (ext.image, "83")])
    fat.image.unlink()
    ext.image.unlink()
    return CardSet(disk, {"p1": fat, "p2": ext})


def ntfs(path: Path, files: dict[str, bytes], delete: list[str], size_mib: int = 16) -> Volume:
    """An NTFS image (mkntfs) with ``files`` in its root (ntfscp); ``delete`` deleted.

    Debian's ntfs-3g ships no tool that deletes without mounting, so the deletion is
    done on the image's bytes as NTFS itself does it (Carrier 2005, ch. 11–13): the
    MFT entry's in-use flag is cleared, its bit in $MFT's $BITMAP and its clusters'
    bits in $Bitmap are cleared, and its entry leaves the directory's $I30 index
    (the following entries move up; the index record's fixups are redone). TSK only
    locates the structures (read-only); `ntfsundelete` then lists the file.
    """
    require("mkntfs", "ntfscp", "ntfsls")
    _blank(path, size_mib)
    _run("mkntfs", "-F", "-f", "-q", path)
    _copy_in(path, files, lambda staged, name: ("ntfscp", "-q", path, staged, f"/{name}"))
    for name in delete:
        _ntfs_delete(path, name)
    volume = Volume(path)
    for name, data in files.items():
        (volume.deleted if name in delete else volume.live)[name] = data
    return volume


def ntfs_folder_gone(path: Path, kept: dict[str, bytes], gone: dict[str, bytes],
                     size_mib: int = 16) -> Volume:
    """An NTFS image whose folder ``GONE`` (holding ``gone``) was deleted with its files,
    and whose MFT entry was then reused by a new small file, so that the deleted
    files' parent reference names an entry that is no folder any more (TSK's and
    Windows' "orphan" files). ``kept`` stay in the root.

    mkntfs makes the volume; wimlib-imagex (Debian's wimtools) writes the tree into
    it through libntfs-3g without mounting; the deletions are done on the bytes as
    in :func:`ntfs`; ntfscp then writes the file that takes the folder's entry.
    """
    require("mkntfs", "ntfscp", "wimlib-imagex")
    tree = path.with_suffix(".tree")
    (tree / "GONE").mkdir(parents=True)
    for name, data in kept.items():
        (tree / name).write_bytes(data)
    for name, data in gone.items():
        (tree / "GONE" / name).write_bytes(data)
    wim = path.with_suffix(".wim")
    _run("wimlib-imagex", "capture", tree, wim)
    _blank(path, size_mib)
    _run("mkntfs", "-F", "-f", "-q", path)
    _run("wimlib-imagex", "apply", wim, "1", path)
    shutil.rmtree(tree)
    wim.unlink()
    for name in gone:  # Windows unlists them from the folder; the folder's record goes
        _ntfs_delete(path, f"GONE/{name}", unlist=False)
    folder = _ntfs_delete(path, "GONE")
    _copy_in(path, {"NEW.TXT": b"a new file takes the folder's MFT entry\n"},
             lambda staged, name: ("ntfscp", "-q", path, staged, f"/{name}"))
    import pytsk3

    fs = pytsk3.FS_Info(pytsk3.Img_Info(str(path)))
    reused = next(e.info.meta for e in fs.open_dir(path="/")
                  if e.info.name.name.decode() == "NEW.TXT")
    assert reused.addr == folder and reused.type == pytsk3.TSK_FS_META_TYPE_REG, \
        "ntfscp did not take the deleted folder's MFT entry"
    volume = Volume(path, live=dict(kept))
    volume.deleted = {f"$OrphanFiles/{name}": data for name, data in gone.items()}
    return volume


def _ntfs_delete(image: Path, name: str, *, unlist: bool = True) -> int:
    """Delete the file or (empty-listed) folder ``name`` (a path from the root) on the
    image's bytes; ``unlist`` also removes it from the root's $I30 index. Returns its
    MFT entry."""
    import pytsk3

    fs = pytsk3.FS_Info(pytsk3.Img_Info(str(image)))
    block = fs.info.block_size
    parent, _, leaf = name.rpartition("/")
    assert not (unlist and parent), "only the root's index is edited"
    entry = next(e.info.meta.addr for e in fs.open_dir(path=f"/{parent}")
                 if e.info.name.name.decode() == leaf)
    data = bytearray(image.read_bytes())

    def runs(inode: int, kind: int, needed: bool = True) -> list[tuple[int, int]]:
        for attribute in fs.open_meta(inode=inode):
            if int(attribute.info.type) == kind:
                return [(int(r.addr), int(r.len)) for r in attribute]
        assert not needed, f"MFT entry {inode} has no attribute {kind:#x}"
        return []

    def clear_bit(inode: int, kind: int, bit: int) -> None:
        start = runs(inode, kind)[0][0] * block  # the bitmaps here are one run
        data[start + bit // 8] &= ~(1 << (bit % 8)) & 0xFF

    # The MFT entry: in-use flag (offset 22) cleared; record size from the boot sector.
    size_code = struct.unpack_from("<b", data, 0x40)[0]
    record = block * size_code if size_code > 0 else 1 << -size_code
    mft = runs(0, 0x80)[0][0] * block + entry * record
    assert data[mft:mft + 4] == b"FILE"
    flags = struct.unpack_from("<H", data, mft + 22)[0]
    struct.pack_into("<H", data, mft + 22, flags & ~1)
    clear_bit(0, 0xB0, entry)  # $MFT's $BITMAP
    # The file's clusters in $Bitmap (a small folder's index is inside its record).
    for start, count in runs(entry, 0x80, needed=False) + runs(entry, 0xA0, needed=False):
        for cluster in range(start, start + count):
            clear_bit(6, 0x80, cluster)
    if not unlist:
        image.write_bytes(bytes(data))
        return entry
    # The root directory's $INDEX_ALLOCATION: one INDX record here.
    indx = runs(5, 0xA0)[0][0] * block
    assert data[indx:indx + 4] == b"INDX"
    usa_at, usa_count = struct.unpack_from("<HH", data, indx + 4)
    usa = [struct.unpack_from("<H", data, indx + usa_at + 2 * i)[0] for i in range(usa_count)]
    for i in range(1, usa_count):  # undo the fixups: each sector's last two bytes
        struct.pack_into("<H", data, indx + i * SECTOR - 2, usa[i])
    node = indx + 0x18
    first, used = struct.unpack_from("<II", data, node)
    at = node + first
    while True:
        reference, length = struct.unpack_from("<QH", data, at)
        if reference & ((1 << 48) - 1) == entry:
            break
        assert not data[at + 12] & 2, f"{name} not in the root index"
        at += length
    end = node + used
    data[at:end - length] = data[at + length:end]  # later entries move up; slack stays
    struct.pack_into("<I", data, node + 4, used - length)
    for i in range(1, usa_count):  # redo the fixups
        sector_end = indx + i * SECTOR - 2
        struct.pack_into("<H", data, indx + usa_at + 2 * i,
                         struct.unpack_from("<H", data, sector_end)[0])
        struct.pack_into("<H", data, sector_end, usa[0])
    image.write_bytes(bytes(data))
    return entry
