"""EWF chunks inflated ahead on a worker thread: the same bytes as reading without it,
in any read order, a corrupt chunk recorded only once it is read, and a forked child
reads through its own worker."""

from __future__ import annotations

import os
import random

import container_images as media
import pytest

from lensprint.worker.evidence.ewf_chunks import EwfChunks
from lensprint.worker.evidence.read_ahead import SpareCoreGate
from lensprint.worker.evidence.sources import EwfMedia, prefetch


_LOOK = SpareCoreGate.__call__  # the gate's own, for its own test


@pytest.fixture(autouse=True)
def spare_core(monkeypatch):
    """The machine's load does not decide what these tests exercise."""
    monkeypatch.setattr(SpareCoreGate, "__call__", lambda self, own_busy: True)


@pytest.fixture(scope="module")
def card_e01(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("read-ahead")
    card = media.sd_card(tmp / "build", seed=41)
    e01 = media.ewf(card.disk, tmp / "card", compression="deflate:fast")[0]
    return e01, card.disk.read_bytes()


def test_reads_in_stream_and_in_random_order_are_the_disk(card_e01):
    e01, disk = card_e01
    handle = EwfMedia([str(e01)], read_ahead=True)
    try:
        ahead = handle.read_ahead
        assert ahead is not None
        # A stream of long reads (verification) schedules a window past each read.
        step = 1 << 20
        assert b"".join(handle.read_at(o, min(step, handle.size - o))
                        for o in range(0, handle.size, step)) == disk
        assert ahead.used_batches > 0
        used = ahead.used_batches
        # Jumps, short reads across chunk edges, and announced reads, seeded.
        rng = random.Random(7)
        for _ in range(200):
            offset = rng.randrange(handle.size)
            length = rng.choice((1, 511, 32768, 40000, 300_000, 2 << 20))
            if rng.random() < 0.3:
                prefetch(handle, offset, offset + length)
            assert handle.read_at(offset, length) == disk[offset:offset + length]
        assert ahead.used_batches > used
    finally:
        handle.close()


def test_a_corrupt_chunk_inflated_ahead_is_recorded_only_when_read(tmp_path, card_e01):
    e01, disk = card_e01
    chunks = EwfChunks([str(e01)], len(disk))
    try:
        index = next(i for i in range(chunks.chunk_count)
                     if (span := chunks.stored_span(i)) and span[3] and span[2] - span[1] > 4000)
        _, start, end, _ = chunks.stored_span(index)
    finally:
        chunks.close()
    broken = tmp_path / "broken.E01"
    image = bytearray(e01.read_bytes())
    image[(start + end) // 2] ^= 0xFF
    broken.write_bytes(bytes(image))
    size = 32768
    handle = EwfMedia([str(broken)], read_ahead=True)
    try:
        prefetch(handle, (index - 2) * size, (index + 3) * size)
        assert handle.read_at((index - 2) * size, size) == \
            disk[(index - 2) * size:(index - 1) * size]
        assert handle.corrupt_chunk_offsets() == []  # inflated ahead, not read yet
        handle.read_at(index * size, size)
        assert handle.corrupt_chunk_offsets() == [index * size]
        assert handle.read_at((index + 1) * size, size) == \
            disk[(index + 1) * size:(index + 2) * size]
    finally:
        handle.close()


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_a_forked_child_reads_through_its_own_worker(card_e01):
    e01, disk = card_e01
    handle = EwfMedia([str(e01)], read_ahead=True)
    try:
        handle.read_at(0, 1 << 20)  # the parent's worker thread exists now
        prefetch(handle, 2 << 20, 3 << 20)
        reader, writer = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: the parent's thread and futures are gone here
            ok = handle.read_at(2 << 20, 1 << 20) == disk[2 << 20:3 << 20]
            os.write(writer, b"1" if ok else b"0")
            os._exit(0)
        os.close(writer)
        answer = os.read(reader, 1)
        os.close(reader)
        _, status = os.waitpid(pid, 0)
        assert os.waitstatus_to_exitcode(status) == 0 and answer == b"1"
    finally:
        handle.close()


def test_the_gate_lets_the_worker_run_only_with_a_core_to_spare():
    # One look every 16 reads: idle first, then others on both cores.
    loads = iter(["0.1 0.1 0.1 1/90 1"] + ["7.0 7.0 7.0 9/160 2"] * 4)
    gate = SpareCoreGate(read=lambda: next(loads), cpus=2)
    answers = [_LOOK(gate, 1) for _ in range(16 * 5)]
    assert all(answers[:16])  # only this reader runnable: the second core is free
    # Others keep both cores busy: off once the smoothed count says so, and it stays.
    assert not any(answers[-16:])
    unknown = SpareCoreGate(read=lambda: "", cpus=2)
    assert _LOOK(unknown, 1)  # no count: a core counts as spare


def test_with_no_core_to_spare_the_reader_inflates_alone(card_e01):
    e01, disk = card_e01
    handle = EwfMedia([str(e01)], read_ahead=True)
    try:
        handle.read_ahead._gate = lambda own_busy: False
        step = 1 << 20
        assert b"".join(handle.read_at(o, min(step, handle.size - o))
                        for o in range(0, handle.size, step)) == disk
        prefetch(handle, 0, 1 << 20)
        assert handle.read_ahead.used_batches == 0 and not handle.read_ahead._pending
    finally:
        handle.close()
