"""Walking containers: GPT and MBR volumes, split raw, archives inside partitions, TAR."""

from __future__ import annotations

import io
import subprocess
import tarfile

import container_images as media

from lensprint.worker.evidence.archives import TarArchive
from lensprint.worker.evidence.disk_image import DiskImage
from lensprint.worker.evidence.members import Member, Problem
from lensprint.worker.evidence.reader import ContainerCache, open_nested, read_evidence_at
from lensprint.worker.evidence.sources import HostFiles, split_raw_segments

MAX = 1 << 30


def _members(container) -> dict[str, Member]:
    found = {}
    for item in container.walk():
        assert not isinstance(item, Problem), item
        found[item.inner_path] = item
    return found


def _content(member: Member) -> bytes:
    return member.open().read_at(0, member.size)


def test_gpt_disk_with_two_partitions(tmp_path):
    media.require("sfdisk")
    one = media.fat16(tmp_path / "one.fat", media.photos(1, ["IMG_0001.JPG"]), [])
    two = media.fat16(tmp_path / "two.fat", media.photos(2, ["IMG_0002.JPG"]), [])
    disk = tmp_path / "gpt.img"
    sectors = [-(-v.image.stat().st_size // 512) for v in (one, two)]
    with open(disk, "wb") as handle:
        handle.truncate((2048 + sum(sectors) + 4096 + 2048) * 512)
    layout = "label: gpt\n" + "".join(
        f"start={start}, size={size}, type=EBD0A0A2-B9E5-4433-87C0-68B6B72699C7\n"
        for start, size in ((2048, sectors[0]), (2048 + sectors[0] + 2048, sectors[1])))
    subprocess.run(["sfdisk", "-q", str(disk)], input=layout, text=True, check=True,
                   capture_output=True)
    with open(disk, "r+b") as handle:
        for start, volume in ((2048, one), (2048 + sectors[0] + 2048, two)):
            handle.seek(start * 512)
            handle.write(volume.image.read_bytes())
    image = DiskImage(HostFiles([disk]))
    assert image.volume_system == "gpt"
    found = _members(image)
    assert _content(found["p1/DCIM/IMG_0001.JPG"]) == one.live["DCIM/IMG_0001.JPG"]
    assert _content(found["p2/DCIM/IMG_0002.JPG"]) == two.live["DCIM/IMG_0002.JPG"]


def test_split_raw_segments_read_as_one_disk(tmp_path):
    card = media.sd_card(tmp_path / "build")
    data = card.disk.read_bytes()
    third = len(data) // 3 // 512 * 512
    for index, chunk in enumerate((data[:third], data[third:2 * third], data[2 * third:])):
        (tmp_path / f"card.{index + 1:03d}").write_bytes(chunk)
    first = str(tmp_path / "card.001")
    assert split_raw_segments(first) == [str(tmp_path / f"card.{i:03d}") for i in (1, 2, 3)]
    live, deleted = card.expected(first)
    cache = ContainerCache()
    for path, content in {**live, **deleted}.items():
        assert read_evidence_at(path, expected_sha256=media.sha256(content), max_bytes=MAX,
                                cache=cache) == content


def test_a_zip_inside_a_fat_partition_is_opened_in_place(tmp_path):
    photos = media.photos(3, ["DCIM/a.jpg", "DCIM/b.jpg"])
    archive = tmp_path / "BACKUP.ZIP"
    media.zip_of(archive, photos)
    volume = media.fat16(tmp_path / "card.fat", {"BACKUP.ZIP": archive.read_bytes()}, [])
    found = _members(DiskImage(HostFiles([volume.image])))
    nested = open_nested(found["DCIM/BACKUP.ZIP"])
    inside = _members(nested)
    assert {name: _content(m) for name, m in inside.items()} == photos
    path = f"{volume.image}!/DCIM/BACKUP.ZIP!/DCIM/b.jpg"
    assert read_evidence_at(path, expected_sha256=media.sha256(photos["DCIM/b.jpg"]),
                            max_bytes=MAX, cache=ContainerCache()) == photos["DCIM/b.jpg"]


def test_tar_members_and_a_truncated_tar(tmp_path):
    photos = media.photos(4, ["sdcard/DCIM/a.jpg", "sdcard/DCIM/b.jpg"])
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w", format=tarfile.USTAR_FORMAT) as archive:
        for name, data in photos.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            archive.addfile(info, io.BytesIO(data))
    whole = tmp_path / "phone.tar"
    whole.write_bytes(buffer.getvalue())
    found = _members(TarArchive(HostFiles([whole])))
    assert {name: _content(m) for name, m in found.items()} == photos
    cut = tmp_path / "cut.tar"
    first_size = 512 + -(-len(photos["sdcard/DCIM/a.jpg"]) // 512) * 512
    cut.write_bytes(buffer.getvalue()[: first_size + 100])  # the second header cut short
    items = list(TarArchive(HostFiles([cut])).walk())
    assert [i.inner_path for i in items if isinstance(i, Member)] == ["sdcard/DCIM/a.jpg"]
    assert any(isinstance(i, Problem) and i.code == "corrupt_archive" for i in items)


def test_ntfs_files_carry_their_mft_entry(tmp_path):
    media.require("mkntfs", "ntfscp")
    image = tmp_path / "ntfs.img"
    with open(image, "wb") as handle:
        handle.truncate(16 << 20)
    subprocess.run(["mkntfs", "-F", "-f", "-q", str(image)], check=True, capture_output=True)
    photos = media.photos(5, ["IMG_0001.JPG", "IMG_0002.JPG"])
    for name, data in photos.items():
        (tmp_path / name).write_bytes(data)
        subprocess.run(["ntfscp", "-q", str(image), str(tmp_path / name), f"/{name}"],
                       check=True, capture_output=True)
    found = _members(DiskImage(HostFiles([image])))
    for name, data in photos.items():
        member = found[name]
        assert _content(member) == data and not member.deleted
        assert member.inode >= 64  # NTFS user files start after the reserved MFT entries


def test_a_deleted_ntfs_file_is_found_through_its_mft_entry_and_read_again(tmp_path):
    photos = media.photos(8, ["IMG_0001.JPG", "IMG_0002.JPG", "IMG_0003.JPG"])
    volume = media.ntfs(tmp_path / "ntfs.img", photos, ["IMG_0002.JPG"])
    # ntfs-3g's own view: the folder no longer lists it, its MFT entry is recoverable.
    listed = subprocess.run(["ntfsls", "-f", str(volume.image)], check=True,
                            capture_output=True, text=True).stdout.split()
    assert listed == ["IMG_0001.JPG", "IMG_0003.JPG"]
    undelete = subprocess.run(["ntfsundelete", "-s", str(volume.image)], check=True,
                              capture_output=True, text=True).stdout
    assert "IMG_0002.JPG" in undelete and "100%" in undelete

    found = _members(DiskImage(HostFiles([volume.image])))
    assert sorted(found) == sorted(photos)
    for name, data in photos.items():
        assert _content(found[name]) == data
        assert found[name].deleted == (name == "IMG_0002.JPG")
    assert found["IMG_0002.JPG"].inode >= 64  # its MFT entry
    path = f"{volume.image}!/IMG_0002.JPG"
    assert read_evidence_at(path, expected_sha256=media.sha256(photos["IMG_0002.JPG"]),
                            max_bytes=MAX, cache=ContainerCache()) == photos["IMG_0002.JPG"]


def test_files_read_through_their_runs_are_the_bytes_tsk_reads(tmp_path):
    """FAT and ext files are read straight through their data runs: the same bytes as
    TSK's read_random, for contiguous files, a fragmented one, and at every offset
    (reads across the fragments' boundary); deleted files are still read by TSK."""
    media.require("mcopy", "mdel")
    card = media.sd_card(tmp_path / "card")  # p1 FAT16, p2 ext4, one deleted in each
    fragmented = media.fat16(tmp_path / "frag.fat", media.photos(
        91, ["IMG_0001.JPG", "IMG_0002.JPG", "IMG_0003.JPG"]), ["IMG_0002.JPG"])
    big = media.photos(92, ["IMG_0004.JPG"], size=(960, 720))["IMG_0004.JPG"]
    (tmp_path / "IMG_0004.JPG").write_bytes(big)  # into IMG_0002's freed clusters, then on
    subprocess.run(["mcopy", "-i", str(fragmented.image), str(tmp_path / "IMG_0004.JPG"),
                    "::DCIM/IMG_0004.JPG"], check=True, capture_output=True)
    fragmented.live["DCIM/IMG_0004.JPG"] = big
    direct_reads = 0
    for image, volume_live in ((card.disk, None), (fragmented.image, fragmented.live)):
        container = DiskImage(HostFiles([image]))
        for path, member in _members(container).items():
            source = member.open()
            tsk = source._file.read_random(0, member.size)
            assert source.read_at(0, member.size) == tsk, path
            direct_reads += source._plain is not None
            assert (source._plain is None) == member.deleted, path
            for offset in range(0, member.size, 3001):  # odd offsets and lengths
                assert source.read_at(offset, 5000) == tsk[offset:offset + 5000], (path, offset)
        if volume_live:
            plain = {p: m.open()._plain for p, m in _members(container).items()}
            assert len(plain["DCIM/IMG_0004.JPG"]) > 1, "the big photo is not fragmented"
            assert {p: _content(m) for p, m in _members(container).items()
                    if not m.deleted} == volume_live
    assert direct_reads >= 5
