"""worker.supervisor: a child that dies unasked is restarted; a stop request is passed on."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

# The child dies with status 1 on its first run (as Celery does on "Unrecoverable
# error"), then runs until SIGTERM and exits 0.
CHILD = """
import pathlib, signal, sys, time
runs = pathlib.Path(sys.argv[1])
runs.write_text(runs.read_text() + "x" if runs.exists() else "x")
if len(runs.read_text()) == 1:
    sys.exit(1)
signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
while True:
    time.sleep(0.05)
"""

SUPERVISOR = """
import sys
from lensprint.worker import supervisor
supervisor.FIRST_BACKOFF_S = 0.1
sys.exit(supervisor.supervise([sys.executable, "-c", sys.argv[1], sys.argv[2]], {}))
"""


def test_dead_child_is_restarted_and_sigterm_stops_both(tmp_path: Path):
    runs = tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, "-c", SUPERVISOR, CHILD, str(runs)],
                            stdout=subprocess.PIPE, text=True,
                            env=dict(os.environ), start_new_session=True)
    try:
        deadline = time.monotonic() + 30
        while not (runs.exists() and runs.read_text() == "xx"):
            assert time.monotonic() < deadline, "the child was not restarted"
            assert proc.poll() is None
            time.sleep(0.05)
        time.sleep(0.3)  # the second child has installed its SIGTERM handler
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0  # the child's own status after a clean stop
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        output = proc.stdout.read()
        proc.stdout.close()
    assert runs.read_text() == "xx"  # restarted once, not again after the stop
    assert "exited with status 1; restarting" in output
