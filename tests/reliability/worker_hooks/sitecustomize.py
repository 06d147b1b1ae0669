"""Test-only hooks on a worker process's job claims, so reliability tests do not race.

Tests that need several processes to share a queue, or a kill to land while jobs
are running, cannot rely on timing: since the analysis got fast, one worker may
drain the queue before the other has started, and a job seen running may finish
before the kill. A test puts this folder on ``PYTHONPATH`` (see
``faults.claim_barrier`` and ``faults.ClaimHold``); Python then imports this
module at start-up in every lensprint process, and forked or spawned children
inherit it. Both hooks act right after a *successful* claim, which is the real
one, made first; nothing here changes what a job does.

``LENSPRINT_TEST_CLAIM_BARRIER=<folder>:<N>``
    After its first claim a process writes ``<folder>/<pid>`` and waits until N
    such files exist, so N distinct processes each hold (and finish) a job.
``LENSPRINT_TEST_CLAIM_HOLD=<folder>``
    While ``<folder>/hold`` exists, a process that claims a job writes
    ``<folder>/held-<pid>-<n>`` and keeps the job (running) until the file is gone,
    so a kill is sure to find jobs running.
``LENSPRINT_TEST_STORE_HOLD=<folder>``
    The same, at the start of the transaction that stores a job's results (its row
    locked, its connection checked out), so connections dropped meanwhile are sure
    to break a running task's transaction and not only idle pooled connections,
    which the engine's pre-ping replaces unseen.

Each wait gives up after ``_TIMEOUT_S``; the test's own assertions then report.
"""

from __future__ import annotations

import itertools
import os
import time
from pathlib import Path

_TIMEOUT_S = 180.0
_barrier = os.environ.get("LENSPRINT_TEST_CLAIM_BARRIER")
_hold = os.environ.get("LENSPRINT_TEST_CLAIM_HOLD")
_store_hold = os.environ.get("LENSPRINT_TEST_STORE_HOLD")


def _wait(done) -> None:
    deadline = time.monotonic() + _TIMEOUT_S
    while not done() and time.monotonic() < deadline:
        time.sleep(0.05)


_held = itertools.count()


def _hold_while_engaged(folder_text: str) -> None:
    folder = Path(folder_text)
    if (folder / "hold").exists():
        (folder / f"held-{os.getpid()}-{next(_held)}").touch()
        _wait(lambda: not (folder / "hold").exists())


if _barrier or _hold:
    import lensprint.worker.jobs as _jobs

    _real_claim = _jobs.claim_job
    _arrived: set[int] = set()

    def _claim_with_hooks(*args, **kwargs):
        claimed = _real_claim(*args, **kwargs)
        if not claimed:
            return claimed
        pid = os.getpid()
        if _barrier and pid not in _arrived:
            folder_text, _, count_text = _barrier.rpartition(":")
            folder = Path(folder_text)
            _arrived.add(pid)
            (folder / str(pid)).touch()
            _wait(lambda: len(list(folder.iterdir())) >= int(count_text))
        if _hold:
            _hold_while_engaged(_hold)
        return claimed

    _jobs.claim_job = _claim_with_hooks

if _store_hold:
    import lensprint.worker.jobs as _jobs

    _real_lock = _jobs._lock_unfinished

    def _lock_with_hold(*args, **kwargs):
        locked = _real_lock(*args, **kwargs)
        _hold_while_engaged(_store_hold)
        return locked

    _jobs._lock_unfinished = _lock_with_hold
