"""Bad containers get a reason and the batch goes on: broken EWF sets, unknown
partitions, corrupt FAT, a directory loop, archive bombs, a deleted file overwritten."""

from __future__ import annotations

import io
import json
import shutil
import subprocess
import zipfile

import container_images as media
import pytest
from sqlalchemy import select

from lensprint.plugin import api
from lensprint.plugin.container_walk import ContainerLimits
from lensprint.plugin.ingest import register_paths
from lensprint.schema.containers import ContainerEvidence
from lensprint.schema.database import make_engine, session_factory
from lensprint.schema.evidence import CaseItem, IngestProblem
from lensprint.schema.jobs import AnalysisJob
from lensprint.worker.evidence.ewf_chunks import EwfChunks


@pytest.fixture
def factory(sqlite_url):
    api.init_database(sqlite_url)
    engine = make_engine(sqlite_url)
    yield session_factory(engine)
    engine.dispose()


def _problems(factory) -> dict[str, tuple[str, str]]:
    with factory() as session:
        return {p.path: (p.code, p.message) for p in session.scalars(select(IngestProblem))}


def _items(factory) -> dict[str, CaseItem]:
    with factory() as session:
        items = {i.source_path: i for i in session.scalars(select(CaseItem))}
        for item in items.values():
            session.expunge(item)
        return items


def test_truncated_and_incomplete_ewf_sets_are_recorded_and_the_batch_goes_on(tmp_path,
                                                                                factory):
    card = media.sd_card(tmp_path / "build")
    built = tmp_path / "built"
    built.mkdir()
    split = media.ewf(card.disk, built / "split", segment_bytes=1 << 20, compression="none")
    seized = tmp_path / "seized"
    (seized / "missing").mkdir(parents=True)
    for segment in split:
        if segment.suffix != ".E02":  # the set lacks its second segment
            shutil.copy(segment, seized / "missing" / segment.name)
    whole = media.ewf(card.disk, built / "whole")[0]
    (seized / "cut.E01").write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    photo = media.photos(3, ["IMG_9000.JPG"])["IMG_9000.JPG"]
    (seized / "IMG_9000.JPG").write_bytes(photo)

    summary = register_paths(factory, [seized], "bad-ewf")

    problems = _problems(factory)
    assert problems[str(seized / "missing" / "split.E01")][0] == "ewf_incomplete"
    assert problems[str(seized / "cut.E01")][0] == "ewf_incomplete"
    assert "segment missing or truncated" in problems[str(seized / "cut.E01")][1]
    assert str(seized / "IMG_9000.JPG") in _items(factory)  # the batch went on
    assert summary.registered == 1


def test_unknown_partition_corrupt_fat_and_directory_loop(tmp_path, factory):
    media.require("debugfs")
    build = tmp_path / "build"
    build.mkdir()
    fat = media.fat16(build / "p1.fat", media.photos(4, ["IMG_0100.JPG"]), [])
    blank = build / "p2.blank"
    blank.write_bytes(bytes(4 << 20))  # a partition whose type TSK knows no file system of
    seized = tmp_path / "seized"
    seized.mkdir()
    media.mbr_disk(seized / "two.dd", [(fat.image, "6"), (blank, "83")])
    corrupt = seized / "corrupt-fat.img"
    shutil.copy(fat.image, corrupt)
    with open(corrupt, "r+b") as handle:  # the BIOS parameter block zeroed
        handle.seek(11)
        handle.write(bytes(51))
    looped = media.ext4(seized / "looped.img", media.photos(5, ["IMG_0200.JPG"]), [])
    subprocess.run(["debugfs", "-w", "-R", "ln /DCIM /DCIM/again", str(looped.image)],
                   check=True, capture_output=True)

    register_paths(factory, [seized], "bad-media")

    problems, items = _problems(factory), _items(factory)
    assert f"{seized / 'two.dd'}!/p1/DCIM/IMG_0100.JPG" in items
    code, message = problems[f"{seized / 'two.dd'}!/p2"]
    assert code == "unknown_filesystem" and "Linux (0x83)" in message
    assert problems[str(corrupt)][0] == "unknown_filesystem"
    assert f"{looped.image}!/DCIM/IMG_0200.JPG" in items
    assert problems[f"{looped.image}!/DCIM/again"][0] == "directory_loop"


def _nested_zip(depth: int, payload: bytes) -> bytes:
    data = payload
    for level in range(depth):
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(f"level{level}.zip" if level else "IMG_0001.JPG", data)
        data = buffer.getvalue()
    return data


def test_archive_bombs_are_bounded(tmp_path, factory):
    photo = media.photos(6, ["p.jpg"])["p.jpg"]
    seized = tmp_path / "seized"
    seized.mkdir()
    (seized / "deep.zip").write_bytes(_nested_zip(8, photo))
    with zipfile.ZipFile(seized / "big.zip", "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("IMG_0.JPG", photo)
        archive.writestr("zeros.bin", bytes(8 << 20))  # 8 MiB that deflate to ~8 KiB
        archive.writestr("IMG_1.JPG", photo[::-1])
    with zipfile.ZipFile(seized / "many.zip", "w") as archive:
        for index in range(20):
            archive.writestr(f"f{index:02d}.txt", b"x")
    (seized / "shallow.zip").write_bytes(_nested_zip(2, photo))
    limits = ContainerLimits(max_depth=4, max_archive_bytes=4 << 20, max_files=10)

    register_paths(factory, [seized], "bombs", container_limits=limits)

    problems, items = _problems(factory), _items(factory)
    deep = [(path, code) for path, (code, _) in problems.items() if path.startswith(
        str(seized / "deep.zip"))]
    assert len(deep) == 1 and deep[0][1] == "archive_bomb"
    assert deep[0][0].count("!/") == 4  # stopped at the depth limit
    assert problems[str(seized / "big.zip")][0] == "archive_bomb"
    assert "uncompressed bytes" in problems[str(seized / "big.zip")][1]
    assert f"{seized / 'big.zip'}!/IMG_0.JPG" in items  # what came before the bound stays
    assert f"{seized / 'big.zip'}!/IMG_1.JPG" not in items
    assert problems[str(seized / "many.zip")] == ("archive_bomb",
                                                  "walk stopped: more than 10 files")
    assert f"{seized / 'shallow.zip'}!/level1.zip!/IMG_0001.JPG" in items


def _card_with_reused_clusters(folder, seed: int, free_again: bool):
    volume = media.fat16(folder / "card.img", media.photos(seed, ["IMG_0001.JPG",
                                                                  "IMG_0002.JPG"]),
                         ["IMG_0001.JPG"])
    filler = folder / "NOTES.TXT"
    filler.write_bytes(b"overwrites the freed clusters " * 2000)
    # Into the root folder: the freed clusters are reused, the DCIM entry stays.
    subprocess.run(["mcopy", "-i", str(volume.image), str(filler), "::NOTES.TXT"],
                   check=True, capture_output=True)
    if free_again:
        subprocess.run(["mdel", "-i", str(volume.image), "::NOTES.TXT"], check=True,
                       capture_output=True)
    return volume


def test_a_deleted_jpeg_whose_clusters_were_reused_fails_with_a_reason(tmp_path, sqlite_url):
    media.require("mcopy", "mdel")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    taken = _card_with_reused_clusters(tmp_path / "a", 7, free_again=False)
    freed = _card_with_reused_clusters(tmp_path / "b", 8, free_again=True)
    api.init_database(sqlite_url)

    api.ingest([taken.image, freed.image], "reused", database_url=sqlite_url, processes=1)

    engine = make_engine(sqlite_url)
    try:
        factory = session_factory(engine)
        # Clusters now held by a live file: TSK reads no further than the free ones.
        code, message = _problems(factory)[f"{taken.image}!/DCIM/_MG_0001.JPG"]
        assert code == "deleted_unreadable" and "bytes readable" in message
        with factory() as session:
            # Clusters reused and freed again: other bytes, analysed and failed.
            item = session.scalar(select(CaseItem).where(
                CaseItem.source_path == f"{freed.image}!/DCIM/_MG_0001.JPG"))
            assert item is not None and item.deleted  # never dropped silently
            job = session.scalar(select(AnalysisJob).where(AnalysisJob.file_id == item.file_id))
            assert job.status.value == "failed" and job.error_code == "not_an_image", \
                (job.error_code, job.error_reason)
            for volume in (taken, freed):
                live = session.scalar(select(CaseItem).where(
                    CaseItem.source_path == f"{volume.image}!/DCIM/IMG_0002.JPG"))
                assert not live.deleted
    finally:
        engine.dispose()


def test_a_corrupt_ewf_chunk_fails_the_stored_hash_verification(tmp_path, factory):
    card = media.sd_card(tmp_path / "build", seed=81)
    e01 = media.ewf(card.disk, tmp_path / "card", compression="none")[0]
    photo = next(iter(card.partitions["p1"].live.values()))
    image = bytearray(e01.read_bytes())
    image[image.index(photo[1000:1400]) + 200] ^= 0xFF  # inside one stored chunk
    e01.write_bytes(bytes(image))

    register_paths(factory, [e01], "corrupt")

    with factory() as session:
        container = session.scalar(select(ContainerEvidence))
        assert container.verification == "mismatch", container.verification_detail
    # The chunk also holds p1's folder entries: libewf reads it as zeros without an
    # error, so p1's files are not found. That is said, with where, and the walk
    # went on.
    chunk_at = card.disk.read_bytes().index(photo[1000:1400]) // 32768 * 32768
    code, message = _problems(factory)[str(e01)]
    assert code == "corrupt_chunks", message
    assert message.startswith(f"1 EWF chunk(s) fail their checksum (media offsets {chunk_at})")
    live, deleted = card.expected(e01)
    assert {p for p in {*live, *deleted} if "!/p2/" in p} <= set(_items(factory))


def _e01_with_a_corrupt_chunk_in(data: bytes, disk_image, tmp_path, compression):
    """(E01 of ``disk_image``, media offset of the chunk corrupted in the middle of the
    contiguous bytes ``data``, those bytes as libewf then reads them)."""
    disk = disk_image.read_bytes()
    assert len(data) > 4 * 32768
    at = disk.index(data)
    chunk_at = (at + len(data) // 2) // 32768 * 32768  # well inside ``data``
    e01 = media.ewf(disk_image, tmp_path / "card", compression=compression)[0]
    chunks = EwfChunks([str(e01)], len(disk))
    try:
        segment, start, end, compressed = chunks.stored_span(chunk_at // 32768)
    finally:
        chunks.close()
    assert segment == 0 and compressed == (compression != "none")
    image = bytearray(e01.read_bytes())
    if not compressed:  # stored as is, followed by its Adler-32
        assert image[start:end - 4] == disk[chunk_at:chunk_at + 32768]
    image[(start + end) // 2] ^= 0xFF
    e01.write_bytes(bytes(image))
    return e01, chunk_at, disk[at:chunk_at] + bytes(32768) + disk[chunk_at + 32768:at + len(data)]


def _break_the_chunk_table_checksum(e01, media_size: int, chunk_at: int) -> None:
    """Flip the Adler-32 of the E01's (one) chunk table: the chunk reader then places
    none of its chunks, and libewf reads them alone through the table2 copy."""
    chunks = EwfChunks([str(e01)], media_size)
    try:
        table = chunks._tables[0]
        checksum_at = table.entries_at + 4 * table.count
    finally:
        chunks.close()
    image = bytearray(e01.read_bytes())
    image[checksum_at] ^= 0xFF
    e01.write_bytes(bytes(image))
    chunks = EwfChunks([str(e01)], media_size)
    try:
        assert chunks.stored_span(chunk_at // 32768) is None  # libewf's to read
    finally:
        chunks.close()


@pytest.mark.parametrize("compression", ["none", "deflate:fast"])
@pytest.mark.parametrize("libewf_alone", [False, True])
def test_a_file_over_a_corrupt_ewf_chunk_is_registered_as_read_and_fails_with_the_reason(
        tmp_path, sqlite_url, compression, libewf_alone):
    """Whether the chunk reader places the chunk or libewf reads it alone (its table
    fails its checksum too; libewf's checksum-error list then names the chunk)."""
    files = media.photos(83, ["IMG_0000.JPG"], size=(1600, 1200))
    files.update(media.photos(84, ["IMG_0001.JPG"]))
    volume = media.fat16(tmp_path / "card.fat", files, [])
    big, small = volume.live["DCIM/IMG_0000.JPG"], volume.live["DCIM/IMG_0001.JPG"]
    e01, chunk_at, read = _e01_with_a_corrupt_chunk_in(big, volume.image, tmp_path,
                                                       compression)
    if libewf_alone:
        _break_the_chunk_table_checksum(e01, volume.image.stat().st_size, chunk_at)
    api.init_database(sqlite_url)

    api.ingest([e01], "corrupt", database_url=sqlite_url, processes=1)

    engine = make_engine(sqlite_url)
    try:
        factory = session_factory(engine)
        code, message = _problems(factory)[str(e01)]
        assert code == "corrupt_chunks" and f"media offsets {chunk_at})" in message, message
        assert "1 file(s) lie in them" in message and "IMG_0000.JPG" in message, message
        items = _items(factory)
        with factory() as session:
            jobs = {path: session.scalar(select(AnalysisJob).where(
                AnalysisJob.file_id == item.file_id)) for path, item in items.items()}
            bad = jobs[f"{e01}!/DCIM/IMG_0000.JPG"]
            # Registered with the hash of the bytes as read (zeros where the chunk is).
            assert bad.file.sha256 == media.sha256(read) != media.sha256(big)
            assert bad.status.value == "failed" and bad.error_code == "corrupt_chunks", \
                (bad.error_code, bad.error_reason)
            assert str(chunk_at) in bad.error_reason and media.sha256(read) in bad.error_reason
            good = jobs[f"{e01}!/DCIM/IMG_0001.JPG"]
            assert good.file.sha256 == media.sha256(small)
            assert good.error_code != "corrupt_chunks", good.error_reason
    finally:
        engine.dispose()
    # The report says it per file: failed, with the reason.
    rows = {row["path"]: row for row in json.loads(
        api.report("corrupt", "json", database_url=sqlite_url))}
    row = rows[f"{e01}!/DCIM/IMG_0000.JPG"]
    assert row["sha256"] == media.sha256(read) and row["predicted_camera"] is None
    assert row["error"].startswith("corrupt_chunks: 1 EWF chunk(s) under this file"), row


def test_a_stored_zip_member_over_a_corrupt_ewf_chunk_fails_with_the_reason(tmp_path,
                                                                           sqlite_url):
    """Nested: the chunk lies under a member stored (not deflated, so no CRC is checked
    on the way) in a ZIP on a FAT partition of the E01."""
    media.require("mcopy")
    photos = media.photos(85, ["IMG_0000.JPG"], size=(1600, 1200))
    photos.update(media.photos(86, ["IMG_0001.JPG"]))
    archive = tmp_path / "PHONE.ZIP"
    media.zip_of(archive, photos, stored=True)
    volume = media.fat16(tmp_path / "card.fat", {"PHONE.ZIP": archive.read_bytes()}, [])
    e01, _, read = _e01_with_a_corrupt_chunk_in(photos["IMG_0000.JPG"], volume.image,
                                                tmp_path, "none")
    api.init_database(sqlite_url)

    api.ingest([e01], "nested", database_url=sqlite_url, processes=1)

    engine = make_engine(sqlite_url)
    try:
        factory = session_factory(engine)
        path = f"{e01}!/DCIM/PHONE.ZIP!/IMG_0000.JPG"
        code, message = _problems(factory)[str(e01)]
        assert code == "corrupt_chunks" and path in message, message
        with factory() as session:
            item = session.scalar(select(CaseItem).where(CaseItem.source_path == path))
            job = session.scalar(select(AnalysisJob).where(AnalysisJob.file_id == item.file_id))
            assert job.file.sha256 == media.sha256(read)
            assert job.error_code == "corrupt_chunks", (job.error_code, job.error_reason)
            other = session.scalar(select(CaseItem).where(
                CaseItem.source_path == f"{e01}!/DCIM/PHONE.ZIP!/IMG_0001.JPG"))
            assert other.file.sha256 == media.sha256(photos["IMG_0001.JPG"])
    finally:
        engine.dispose()
