"""Test-only hook: every worker process holds its first job until N processes hold one.

Tests that check that *several* worker processes shared a queue cannot rely on
timing: since the analysis got fast, one worker may drain the queue before the
other has started. A test puts this folder on ``PYTHONPATH`` and sets
``LENSPRINT_TEST_CLAIM_BARRIER=<folder>:<N>``; Python then imports this module at
start-up in every lensprint process (and the forked or spawned children inherit
it). After its first successful claim, a process writes ``<folder>/<pid>`` and
waits until N such files exist, so N distinct processes each hold (and then
finish) at least one job, whatever the machine's load. The wait gives up after
``_TIMEOUT_S``; the test's own assertions then report what happened.

Nothing here changes what a job does: the claim is the real one, made first.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

_TIMEOUT_S = 180.0
_setting = os.environ.get("LENSPRINT_TEST_CLAIM_BARRIER")

if _setting:
    folder_text, _, count_text = _setting.rpartition(":")
    _folder, _count = Path(folder_text), int(count_text)
    _arrived: set[int] = set()

    import lensprint.worker.jobs as _jobs

    _real_claim = _jobs.claim_job

    def _claim_then_wait(*args, **kwargs):
        claimed = _real_claim(*args, **kwargs)
        pid = os.getpid()
        if claimed and pid not in _arrived:
            _arrived.add(pid)
            (_folder / str(pid)).touch()
            deadline = time.monotonic() + _TIMEOUT_S
            while len(list(_folder.iterdir())) < _count and time.monotonic() < deadline:
                time.sleep(0.05)
        return claimed

    _jobs.claim_job = _claim_then_wait
