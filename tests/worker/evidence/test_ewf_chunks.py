"""EWF media read chunk by chunk with libdeflate: byte-identical to the acquired disk in
every flavour ewfacquire writes, and a chunk that fails its checksum is libewf's to read."""

from __future__ import annotations

import container_images as media
import pytest

from lensprint.worker.evidence.ewf_chunks import EwfChunks, UnsupportedLayoutError
from lensprint.worker.evidence.sources import EwfMedia


def _stream(source, size: int, step: int) -> bytes:
    return b"".join(source.read_at(offset, min(step, size - offset))
                    for offset in range(0, size, step))


@pytest.mark.parametrize(("compression", "segment_bytes"), [
    ("deflate:fast", None), ("deflate:best", None), ("none", None), ("none", 1 << 20)])
def test_the_media_stream_is_the_acquired_disk(tmp_path, compression, segment_bytes):
    card = media.sd_card(tmp_path / "build")
    segments = media.ewf(card.disk, tmp_path / "card", compression=compression,
                         segment_bytes=segment_bytes)
    assert (len(segments) > 1) == bool(segment_bytes)
    disk = card.disk.read_bytes()
    handle = EwfMedia([str(s) for s in segments])
    try:
        assert handle.inflater == "libdeflate"
        assert handle.size == len(disk)
        # Long reads (verification, hashing) and TSK's sector-sized ones alike.
        assert _stream(handle, handle.size, 4 << 20) == disk
        for offset, length in ((0, 512), (32768 - 7, 20), (len(disk) - 300, 300),
                               (1 << 20, 70000)):
            assert handle.read_at(offset, length) == disk[offset:offset + length]
    finally:
        handle.close()


@pytest.mark.parametrize("ewf_format", ["encase1", "encase2", "encase5", "ftk", "smart",
                                        "linen6", "ewfx"])
def test_every_flavour_ewfacquire_writes_is_read_by_the_chunk_reader(tmp_path, ewf_format):
    # EnCase 1 and SMART keep the chunks inside the table section, SMART has the
    # 94-byte volume section, the others a sectors section before each table.
    card = media.sd_card(tmp_path / "build")
    segments = media.ewf(card.disk, tmp_path / "card", compression="deflate:best",
                         ewf_format=ewf_format)
    handle = EwfMedia([str(s) for s in segments])
    try:
        assert handle.inflater == "libdeflate"
        assert _stream(handle, handle.size, 4 << 20) == card.disk.read_bytes()
    finally:
        handle.close()


def _stored_span(chunks: EwfChunks, index: int) -> tuple[int, int]:
    """(file offset, length) of chunk ``index``'s stored bytes in a one-table set."""
    table = chunks._tables[0]
    entries = chunks._table_entries(0)
    start = table.base + (entries[index] & 0x7FFFFFFF)
    end = table.base + (entries[index + 1] & 0x7FFFFFFF)
    return start, end - start


@pytest.mark.parametrize("compression", ["none", "deflate:best"])
def test_a_chunk_failing_its_checksum_is_read_by_libewf(tmp_path, compression):
    card = media.sd_card(tmp_path / "build")
    e01 = media.ewf(card.disk, tmp_path / "card", compression=compression)[0]
    chunks = EwfChunks([str(e01)], card.disk.stat().st_size)
    # The first chunk of the first photo (a JPEG chunk: stored uncompressed with its
    # Adler-32 when compression does not pay, else a zlib stream).
    disk = card.disk.read_bytes()
    photo = next(iter(card.partitions["p1"].live.values()))
    index = disk.index(photo[:4096]) // chunks.chunk_size
    assert chunks.chunk(index) == \
        disk[index * chunks.chunk_size:(index + 1) * chunks.chunk_size]
    start, length = _stored_span(chunks, index)
    chunks.close()
    image = bytearray(e01.read_bytes())
    image[start + length // 2] ^= 0xFF
    e01.write_bytes(bytes(image))

    handle = EwfMedia([str(e01)])
    try:
        assert handle._chunks.chunk(index) is None
        span = (index * chunks.chunk_size, chunks.chunk_size)
        # What libewf gives there is what is read (today: zeros, without an error;
        # the stored-hash verification then reports a mismatch).
        assert handle.read_at(*span) == handle._libewf_read(*span)
        # libewf's own checksum-error list names it too (read through ctypes from
        # the shipped wheel): what catches chunks libewf reads alone.
        assert handle._libewf_errors is not None and handle.unchecked_reads == 0
        assert handle._libewf_errors.byte_ranges() == [span]
        assert handle.corrupt_chunk_offsets() == [span[0]]
        # The chunks around it still come from libdeflate, and are the disk's.
        before = ((index - 1) * chunks.chunk_size, chunks.chunk_size)
        assert handle._chunks.chunk(index - 1) == disk[before[0]:before[0] + before[1]]
    finally:
        handle.close()


def test_a_set_this_reader_cannot_follow_is_left_to_libewf(tmp_path):
    card = media.sd_card(tmp_path / "build")
    segments = media.ewf(card.disk, tmp_path / "card", segment_bytes=1 << 20,
                         compression="none")
    with pytest.raises(UnsupportedLayoutError, match="chunks in tables"):
        EwfChunks([str(segments[0])], card.disk.stat().st_size)  # later segments absent
    not_ewf = tmp_path / "x.E01"
    not_ewf.write_bytes(b"EVF2\r\n\x81\x00" + bytes(500))
    with pytest.raises(UnsupportedLayoutError, match="not an EWF-E01"):
        EwfChunks([str(not_ewf)], 1 << 20)


def test_a_pyewf_build_whose_layout_was_not_checked_gives_no_error_list(tmp_path, monkeypatch):
    """The handle pointer is read from pyewf's object only for builds checked to have
    that layout: on another the confirming call could crash the process, so the
    list is simply not available and reads libewf serves alone are counted."""
    import pyewf

    from lensprint.worker.evidence import libewf_errors

    with pytest.raises(OSError, match="layout was not checked"):
        libewf_errors.ChecksumErrors(object(), "", "19990101")
    card = media.sd_card(tmp_path / "build")
    e01 = media.ewf(card.disk, tmp_path / "card", compression="deflate:fast")[0]
    monkeypatch.setattr(pyewf, "get_version", lambda: "19990101")
    handle = EwfMedia([str(e01)])
    try:
        assert handle._libewf_errors is None
        assert _stream(handle, handle.size, 4 << 20) == card.disk.read_bytes()
    finally:
        handle.close()


@pytest.mark.parametrize("compression", ["deflate:fast", "none"])
def test_read_into_gives_the_bytes_of_read_at_through_every_layer(tmp_path, compression):
    """The walk hashes files through one reused buffer (read_into): the same bytes as
    read_at, across chunk, segment and run edges, for live and deleted files."""
    import random

    from lensprint.worker.evidence.disk_image import DiskImage
    from lensprint.worker.evidence.members import Member
    from lensprint.worker.evidence.sources import HostFiles, read_buffer, read_into

    card = media.sd_card(tmp_path / "build")
    e01 = media.ewf(card.disk, tmp_path / "card", compression=compression)[0]
    disk = card.disk.read_bytes()
    parts = []  # the raw disk split in three segments of unequal size
    for number, (start, end) in enumerate(((0, 1_000_003), (1_000_003, 3 << 20),
                                           (3 << 20, len(disk)))):
        parts.append(tmp_path / f"card.{number:03d}")
        parts[-1].write_bytes(disk[start:end])
    buffer = read_buffer(2 << 20)
    rng = random.Random(11)
    live, deleted = card.expected(e01)
    wanted = {path.split("!/", 1)[1]: data for path, data in {**live, **deleted}.items()}
    for source in (EwfMedia([str(e01)]), HostFiles(parts)):
        try:
            spans = [(0, 512), (32768 - 7, 300_000), (1_000_000, 100), (len(disk) - 1000, 5000)]
            spans += [(rng.randrange(len(disk)), rng.choice((1, 40000, 262144, 2 << 20)))
                      for _ in range(40)]
            for offset, length in spans:
                count = read_into(source, offset, buffer[:length])
                assert bytes(buffer[:count]) == disk[offset:offset + length]
            found = 0
            for member in DiskImage(source).walk():
                if isinstance(member, Member) and member.inner_path in wanted:
                    opened = member.open()
                    count = read_into(opened, 0, buffer[:member.size])
                    assert bytes(buffer[:count]) == opened.read_at(0, member.size) == \
                        wanted[member.inner_path]
                    found += 1
            assert found == len(wanted)
        finally:
            source.close()


def test_a_short_read_whose_chunks_were_cached_long_ago_is_served(tmp_path):
    """A short read over one chunk cached long ago (the oldest) and one not cached:
    filling the cache must not evict the first before it is read (it once raised
    KeyError in the middle of a walk)."""
    card = media.sd_card(tmp_path / "build")
    e01 = media.ewf(card.disk, tmp_path / "card", compression="deflate:fast")[0]
    disk = card.disk.read_bytes()
    handle = EwfMedia([str(e01)])
    try:
        size = handle._chunk_size
        handle._cache_chunks = 8
        handle._cached.clear()
        old = 40
        assert handle.read_at(old * size, 512) == disk[old * size:old * size + 512]
        for index in range(old + 2, old + 2 + handle._cache_chunks - 1):  # old is the oldest
            assert handle.read_at(index * size, 100) == disk[index * size:index * size + 100]
        assert list(handle._cached)[0] == old and len(handle._cached) == handle._cache_chunks
        span = (old * size + size - 700, 1400)  # the end of old, the start of old + 1
        assert handle.read_at(*span) == disk[span[0]:span[0] + span[1]]
        assert len(handle._cached) <= handle._cache_chunks
    finally:
        handle.close()
