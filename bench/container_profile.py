"""Where the CPU of registering files goes, phase by phase, in a folder and inside a container.

``bench/ingest.py --containers`` writes the result as each throughput row's ``profile``
block. Each phase is the thread CPU time (``time.thread_time``) spent in a set of
functions, exclusive of the phases nested in them, summed per thread role: the
walking (main) thread, the container's own sha256 thread, the EWF read-ahead
thread. The functions are wrapped for the profiled run only (a wrapper costs about
a microsecond per call, so the profiled totals are a little above the unprofiled
ones, which the block states beside them).
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

# (owner's import path, attribute, phase, kind): "call" times a call, "iter" each
# step of the generator it returns, "context" the with-block of the context manager.
_PHASES = (
    # walking a folder, and walking a disk image (TSK's directory listing and runs)
    ("lensprint.plugin.ingest", "walk_files", "enumerate", "iter"),
    ("lensprint.worker.evidence.disk_image:DiskImage", "walk", "enumerate", "iter"),
    ("lensprint.plugin.container_walk", "open_media", "open_container", "call"),
    ("lensprint.plugin.container_walk", "open_container", "open_container", "call"),
    ("lensprint.worker.evidence.integrity", "ewf_acquisition", "open_container", "call"),
    ("lensprint.worker.evidence.disk_image:_FileSource", "__init__", "open_file", "call"),
    ("lensprint.plugin.container_walk", "prefetch", "announce_next_file", "call"),
    # a folder's file: read and hashed in one loop (hash_file); the container's
    # own first MiB too (the rest is hashed on its thread, _hash_rest)
    ("lensprint.plugin.ingest", "hash_and_sniff", "host_file_read_and_sha256", "call"),
    ("lensprint.worker.evidence_io", "_hash_rest", "container_sha256", "call"),
    # a file inside a container: its sha256 loop, and the reads below it
    ("lensprint.plugin.container_walk", "_hash_member", "file_sha256", "call"),
    ("lensprint.plugin.container_walk", "corrupt_chunks_under", "corrupt_chunk_lookup", "call"),
    ("lensprint.worker.evidence.disk_image:_FileSource", "read_at", "read_file_runs", "call"),
    ("lensprint.worker.evidence.sources:Slice", "read_at", "read_file_runs", "call"),
    ("lensprint.worker.evidence.sources:EwfMedia", "read_at", "read_media", "call"),
    ("lensprint.worker.evidence.read_ahead:ChunkReadAhead", "read", "read_media", "call"),
    ("lensprint.worker.evidence.read_ahead:ChunkReadAhead", "_inflate", "read_chunks", "call"),
    ("lensprint.worker.evidence.ewf_chunks:EwfChunks", "read_chunks", "read_chunks", "call"),
    ("deflate", "zlib_decompress", "inflate", "call"),
    ("lensprint.worker.evidence.ewf_chunks", "_adler", "chunk_adler32", "call"),
    ("lensprint.worker.evidence.sources:EwfMedia", "_libewf_read", "libewf_read", "call"),
    ("lensprint.worker.evidence.sources:HostFiles", "read_at", "read_media", "call"),
    # detection by content, and registration (each transaction's block, commit included)
    ("lensprint.plugin.ingest", "sniff_format", "detect_by_content", "call"),
    ("lensprint.plugin.container_walk", "sniff_format", "detect_by_content", "call"),
    ("lensprint.worker.evidence.sniff", "container_kind", "detect_by_content", "call"),
    ("lensprint.plugin.ingest", "transaction", "registration", "context"),
    ("lensprint.plugin.ingest", "needs_verification", "registration", "call"),
)


def _role() -> str:
    name = threading.current_thread().name
    if name.startswith("sha256"):
        return "container_sha256_thread"
    if name.startswith("ewf-read-ahead"):
        return "read_ahead_thread"
    return "walking_thread" if threading.current_thread() is threading.main_thread() \
        else name


def _owner(path: str) -> Any:
    import importlib

    module, _, cls = path.partition(":")
    owner = importlib.import_module(module)
    return getattr(owner, cls) if cls else owner


class PhaseClock:
    """Thread CPU per (thread role, phase), exclusive of nested phases."""

    def __init__(self) -> None:
        self.seconds: dict[tuple[str, str], float] = defaultdict(float)
        self.calls: dict[tuple[str, str], int] = defaultdict(int)
        self._local = threading.local()
        self._undo: list[tuple[Any, str, Any]] = []

    def _enter(self) -> tuple[list[float], float]:
        stack = self._local.__dict__.setdefault("stack", [])
        stack.append(0.0)
        return stack, time.thread_time()

    def _leave(self, stack: list[float], start: float, name: str) -> None:
        elapsed = time.thread_time() - start
        nested = stack.pop()
        key = (_role(), name)
        self.seconds[key] += elapsed - nested
        self.calls[key] += 1
        if stack:
            stack[-1] += elapsed

    @contextmanager
    def phase(self, name: str) -> Iterator[None]:
        stack, start = self._enter()
        try:
            yield
        finally:
            self._leave(stack, start, name)

    def _wrapped(self, original: Callable, phase: str, kind: str) -> Callable:
        clock = self

        if kind == "iter":
            def stepped(*args, **kwargs):
                items = original(*args, **kwargs)
                while True:
                    with clock.phase(phase):
                        try:
                            item = next(items)
                        except StopIteration:
                            return
                    yield item
            return stepped
        if kind == "context":
            @contextmanager
            def block(*args, **kwargs):
                with clock.phase(phase), original(*args, **kwargs) as value:
                    yield value
            return block

        enter, leave = clock._enter, clock._leave

        def called(*args, **kwargs):  # the common case, kept light
            stack, start = enter()
            try:
                return original(*args, **kwargs)
            finally:
                leave(stack, start, phase)
        return called

    def __enter__(self) -> PhaseClock:
        for path, attribute, phase, kind in _PHASES:
            owner = _owner(path)
            original = owner.__dict__[attribute] if isinstance(owner, type) \
                else getattr(owner, attribute)
            self._undo.append((owner, attribute, original))
            setattr(owner, attribute, self._wrapped(original, phase, kind))
        return self

    def __exit__(self, *exc) -> None:
        for owner, attribute, original in reversed(self._undo):
            setattr(owner, attribute, original)
        self._undo.clear()


def profile_block(run: Callable[[], int], label: str) -> dict[str, Any]:
    """Run ``run()`` (it returns the files registered) under a :class:`PhaseClock`.

    Returns the process CPU, each thread role's CPU by phase, in seconds and in
    microseconds per file, and what of each role's CPU no phase covers (``other``).
    """
    thread_cpu: dict[str, float] = {}
    original_start = threading.Thread.run

    def measured_run(thread: threading.Thread) -> None:
        start = time.thread_time()
        try:
            original_start(thread)
        finally:
            role = _role()
            thread_cpu[role] = thread_cpu.get(role, 0.0) + time.thread_time() - start

    threading.Thread.run = measured_run  # threads started from here on are counted
    try:
        with PhaseClock() as clock:
            process0, main0 = time.process_time(), time.thread_time()
            files = run()
            process_s, main_s = time.process_time() - process0, time.thread_time() - main0
    finally:
        threading.Thread.run = original_start
    thread_cpu["walking_thread"] = main_s
    roles: dict[str, dict[str, Any]] = {}
    for (role, phase), seconds in sorted(clock.seconds.items()):
        roles.setdefault(role, {"phases_s": {}, "calls": {}})
        roles[role]["phases_s"][phase] = seconds
        roles[role]["calls"][phase] = clock.calls[(role, phase)]
    for role, total in thread_cpu.items():
        block = roles.setdefault(role, {"phases_s": {}, "calls": {}})
        block["thread_cpu_s"] = total
        block["phases_s"]["other"] = max(0.0, total - sum(block["phases_s"].values()))
        block["phases_us_per_file"] = {phase: 1e6 * s / max(files, 1)
                                       for phase, s in block["phases_s"].items()}
    return {"path": label, "files": files, "process_cpu_s": process_s,
            "process_cpu_us_per_file": 1e6 * process_s / max(files, 1), "threads": roles}
