"""worker.heap: a worker process keeps its heap across photos (glibc's mallopt).

mallopt changes the process it runs in for good, so every case that calls it for
real runs in a fresh interpreter.
"""

from __future__ import annotations

import logging
import platform
import subprocess
import sys

import pytest

from lensprint.worker import heap

glibc_only = pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="needs glibc")

# Minor page faults of allocating, filling and freeing a 100 MB buffer, averaged over
# five rounds after a first one: fresh pages each round by default (the buffer is
# above glibc's largest dynamic mmap threshold, 32 MB), none once the heap is kept.
FAULTS = """
import json, resource, sys
import numpy as np
from lensprint.worker.heap import keep_heap
setting = keep_heap()
def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
np.ones(100 << 20, np.uint8)
before = faults()
for _ in range(5):
    np.ones(100 << 20, np.uint8)
print(json.dumps([setting.applied, setting.reason, (faults() - before) / 5]))
"""


def _faults(monkeypatch, keep: str) -> tuple[bool, str, float]:
    import json

    monkeypatch.setenv(heap.KEEP_HEAP_ENV, keep)
    out = subprocess.run([sys.executable, "-c", FAULTS], capture_output=True, text=True,
                         check=True)
    applied, reason, faults = json.loads(out.stdout)
    return applied, reason, faults


@glibc_only
def test_kept_heap_gives_a_large_buffer_back_without_fresh_pages(monkeypatch):
    applied, reason, kept = _faults(monkeypatch, "1")
    assert applied and reason == "mmap threshold 256 MB, trim threshold 512 MB"
    off, off_reason, default = _faults(monkeypatch, "0")
    assert not off and off_reason == "LENSPRINT_KEEP_HEAP=0"
    assert default > 20  # fresh pages (2 MB each where huge pages are used) every round
    assert kept <= 2


@pytest.mark.parametrize("value", ["0", "false", "OFF", " no "])
def test_the_setting_turns_it_off(value):
    assert heap.keep_heap({heap.KEEP_HEAP_ENV: value}) == heap.HeapSetting(
        False, "LENSPRINT_KEEP_HEAP=0")


def test_another_libc_is_left_alone_and_said_once(monkeypatch, caplog):
    monkeypatch.setattr(heap, "_glibc", lambda: None)
    with caplog.at_level(logging.INFO, logger=heap.__name__):
        setting = heap.keep_heap({})
    assert setting == heap.HeapSetting(False, "not glibc")
    assert [r.getMessage() for r in caplog.records] == [
        "heap not kept across photos: the C library is not glibc"]


REFUSED = """
import logging, sys
from lensprint.worker import heap
logging.basicConfig(level=logging.INFO, stream=sys.stdout, format="%(message)s")
# glibc accepts every value of the two real parameters (and any unknown parameter
# number); M_MXFAST (1) refuses a value above 160 bytes: the real mallopt refusing.
heap._M_MMAP_THRESHOLD = 1
print(heap.keep_heap({}).reason)
"""


@glibc_only
def test_a_refused_value_is_said_and_nothing_claimed():
    out = subprocess.run([sys.executable, "-c", REFUSED], capture_output=True, text=True,
                         check=True)
    assert out.stdout.splitlines() == [
        "heap not kept across photos: mallopt(M_MMAP_THRESHOLD, 268435456) refused",
        "mallopt(M_MMAP_THRESHOLD) refused"]
