"""EWF chunks inflated ahead of the reader, on one worker thread.

An ingest walk reads a disk image almost sequentially (a card's photos lie one
after the other), and between two reads the reading thread hashes what it read
and registers it. libdeflate (the ``deflate`` package, 0.9) releases the GIL while
it inflates, as ``hashlib`` does while it hashes, so a second thread can inflate
the chunks that follow the last read while the reader hashes: on a machine with
a free core the inflate leaves the reader's critical path. This is the classic
sequential read-ahead of file systems (a window of blocks fetched past the last
read, dropped when reads move elsewhere).

Memory stays flat: at most ``window`` bytes of inflated chunks are kept ahead of
the reader, plus the read in progress. Nothing changes in what is read: a batch
inflated ahead holds exactly what :meth:`EwfChunks.read_chunks` gives, and a
failed checksum is recorded only when the reader takes that chunk, as if it had
inflated it itself.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import CancelledError, Future, ThreadPoolExecutor

from lensprint.worker.evidence.ewf_chunks import Chunk, EwfChunks

_BATCH_CHUNKS = 8  # one task: 256 KiB of 32 KiB chunks (a thread hand-off costs ~20 us)
_WINDOW_BYTES = 4 << 20  # inflated ahead of the last read (one long read of a walk)
_STREAM_READS = 3
_GATE_EVERY = 16  # reads between two looks at the machine's load
_GATE_SMOOTHING = 0.3  # weight of the newest look (the runnable count jumps about)


def _proc_loadavg() -> str:
    with open("/proc/loadavg") as handle:
        return handle.read()


class SpareCoreGate:
    """Whether the machine has a core for the read-ahead thread, looked at every few reads.

    The look is the number of tasks runnable right now (the fourth field of Linux's
    ``/proc/loadavg``), less this reader and its busy worker, smoothed over the
    looks. With no core to spare the worker only adds CPU (thread hand-offs, the
    GIL changing hands) to a walk that takes as long, so the reader inflates alone
    then (bench/ingest.py --containers: at load 8 on 2 cores the realdev E01 walk
    took 18 % more CPU with the thread). Where the count cannot be read, a core
    counts as spare.

    Parameters
    ----------
    read : callable
        Gives ``/proc/loadavg``'s text.
    cpus : int, optional
        Cores this process may run on (default: its affinity mask).
    """

    def __init__(self, read: Callable[[], str] = _proc_loadavg, cpus: int | None = None) -> None:
        self._read = read
        if cpus is None:
            cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") \
                else os.cpu_count() or 1
        self._cpus = cpus
        self._calls = 0
        self._others: float | None = None
        self._spare = True

    def __call__(self, own_busy: int) -> bool:
        """Whether a core is spare; ``own_busy``: this process's threads running now."""
        if self._calls % _GATE_EVERY == 0:
            try:
                runnable = int(self._read().split()[3].split("/")[0])
            except (OSError, IndexError, ValueError):
                runnable = None
            if runnable is not None:
                others = max(0, runnable - own_busy)
                self._others = others if self._others is None else \
                    (1 - _GATE_SMOOTHING) * self._others + _GATE_SMOOTHING * others
                # The reader takes one core; the worker wants a second one.
                self._spare = self._others <= self._cpus - 2 + 0.5
        self._calls += 1
        return self._spare


class ChunkReadAhead:
    """Chunks of ``chunks`` in batches, inflated by one worker thread ahead of reads.

    Three kinds of batches are given to the worker: the batches of a read past its
    first (the reader inflates the first, then takes what the worker finished,
    so a long read is shared); after three reads in a row that each continue the
    previous one, the ``window`` bytes that follow (sequential read-ahead, as
    verification and a card of photos written in order read); and what a caller
    announces with :meth:`prefetch` (the walk announces the next file's bytes).
    Other reads schedule no window, so a walk in an order unlike the disk's does
    not inflate chunks it never reads.

    Parameters
    ----------
    chunks : EwfChunks
        Its ``read_chunks`` is called from the worker thread and the reader alike.
    window : int
        Bytes of chunks scheduled past a sequential read, and the most one
        :meth:`prefetch` schedules; four times that may be pending at once.

    Notes
    -----
    The reader takes a batch the worker has not started yet itself (it cancels
    the task) rather than wait behind the worker's queue. The worker is created in
    the process that uses it: after a fork the child starts its own (a thread
    does not survive ``fork``).
    """

    def __init__(self, chunks: EwfChunks, window: int = _WINDOW_BYTES,
                 gate: Callable[[int], bool] | None = None) -> None:
        self._chunks = chunks
        self._gate = gate or SpareCoreGate()
        self._ahead = max(1, window // chunks.chunk_size)  # in chunks
        self._capacity = 4 * max(1, self._ahead // _BATCH_CHUNKS)  # in tasks
        # batch number -> (first chunk, last chunk, its task): a task inflates the
        # chunks of one batch that were asked for, never the rest of the batch.
        self._pending: OrderedDict[int, tuple[int, int, Future[list[Chunk]]]] = OrderedDict()
        self._pool: ThreadPoolExecutor | None = None
        self._pid = 0
        self._previous_last = -2  # last chunk of the previous read
        self._streak = 0  # reads in a row that continued the one before
        self._spare = True  # the gate's last answer
        # What the bench reports: tasks inflated ahead and used, and dropped unused.
        self.used_batches = 0
        self.wasted_batches = 0

    def prefetch(self, first: int, last: int) -> None:
        """Schedule chunks ``first`` … ``last`` (at most ``window`` bytes of them)."""
        if self._spare:
            self._schedule(first, min(last, first + self._ahead - 1))

    def read(self, first: int, last: int, record: Callable[[int], None]) -> list[bytes | None]:
        """Chunks ``first`` … ``last``; ``record(index)`` for each that failed its checksum."""
        # A file's first chunk may be the previous file's last (clusters < chunks).
        # Three reads in a row make a stream (verification, files written in order);
        # one alone is often a file system's own reads before a jump elsewhere.
        following = self._previous_last <= first <= self._previous_last + 1
        self._streak = self._streak + 1 if following else 0
        self._spare = self._gate(1 + any(f.running() for *_, f in self._pending.values()))
        if self._spare:
            self._schedule((first // _BATCH_CHUNKS + 1) * _BATCH_CHUNKS, last)
            if self._streak >= _STREAM_READS - 1:
                self._schedule(last + 1, last + self._ahead)
        self._previous_last = last
        parts: list[bytes | None] = []
        for batch in range(first // _BATCH_CHUNKS, last // _BATCH_CHUNKS + 1):
            low = max(first, batch * _BATCH_CHUNKS)
            high = min(last, batch * _BATCH_CHUNKS + _BATCH_CHUNKS - 1)
            for index, (data, failed) in zip(range(low, high + 1), self._take(batch, low, high)):
                if failed:
                    record(index)
                parts.append(data)
        return parts

    def _inflate(self, low: int, high: int) -> list[Chunk]:
        return self._chunks.read_chunks(low, high)

    def _take(self, batch: int, low: int, high: int) -> list[Chunk]:
        """Chunks ``low`` … ``high`` of ``batch``: the worker's if it has them or is at
        them, else inflated here."""
        entry = self._pending.pop(batch, None)
        if entry is not None:
            start, end, future = entry
            if future.cancel():
                pass  # not started: inflated here, only what is needed
            elif start <= low and high <= end:
                try:
                    results = future.result()
                except CancelledError:  # cancelled by close() from another thread
                    results = None
                if results is not None:
                    self.used_batches += 1
                    return results[low - start:high - start + 1]
            else:
                self.wasted_batches += 1  # started on other chunks of the batch
        return self._inflate(low, high)

    def _schedule(self, low: int, high: int) -> None:
        high = min(high, self._chunks.chunk_count - 1)
        low = max(low, 0)
        if low > high:
            return
        pool = self._worker()
        for batch in range(low // _BATCH_CHUNKS, high // _BATCH_CHUNKS + 1):
            start = max(low, batch * _BATCH_CHUNKS)
            end = min(high, batch * _BATCH_CHUNKS + _BATCH_CHUNKS - 1)
            known = self._pending.get(batch)
            if known is not None and (known[0] <= start and end <= known[1] or
                                      not known[2].cancel()):
                continue  # already asked for, or under way
            if known is not None:  # widened: one task for the union
                start, end = min(start, known[0]), max(end, known[1])
            self._pending[batch] = (start, end, pool.submit(self._inflate, start, end))
        while len(self._pending) > self._capacity:  # the oldest were never read
            _, (_, _, future) = self._pending.popitem(last=False)
            if not future.cancel():
                self.wasted_batches += 1

    def _worker(self) -> ThreadPoolExecutor:
        if self._pool is None or self._pid != os.getpid():
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="ewf-read-ahead")
            self._pid = os.getpid()
            self._pending.clear()  # a parent's futures never complete in a child
        return self._pool

    def close(self) -> None:
        """Cancel what is scheduled and wait for the batch in progress."""
        for *_, future in self._pending.values():
            future.cancel()
        self._pending.clear()
        if self._pool is not None and self._pid == os.getpid():
            self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = None
