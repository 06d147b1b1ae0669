"""Keep a Celery worker running: restart it when it dies unasked.

Celery's worker can end itself on a broker outage: kombu 5.7 raises
``AttributeError: 'NoneType' object has no attribute 'hostname'`` when a task's
late acknowledgement races the teardown of a dropped Redis connection, and the
worker logs "Unrecoverable error" and exits, with status 0 (seen about once in
ten Redis restarts in tests/reliability/test_service_outages.py). Its tasks are safe
(acknowledged late, idempotent; the ingest's reaper requeues jobs of dead
processes), but a machine without a worker stalls the batch. So ``lensprint
worker`` runs the Celery worker as a child process and starts a new one whenever
it ends without having been asked to stop, whatever its exit status.

Signals: SIGTERM and SIGINT are passed to the child (Celery's handler only sets a
"should stop" flag, so a second copy from a ``kill`` of the whole process group
is harmless), and the supervisor then waits for the child and exits with its
status. A SIGKILL of the group ends both.
"""

from __future__ import annotations

import signal
import subprocess
import time
from collections.abc import Sequence

# Seconds before a restart, doubled after each quick death up to the maximum, so a
# worker that cannot start at all (a bad broker URL) does not spin.
FIRST_BACKOFF_S = 1.0
MAX_BACKOFF_S = 30.0
# A child that ran this long counts as having started well: backoff starts over.
HEALTHY_RUN_S = 60.0


def supervise(command: Sequence[str], env: dict[str, str]) -> int:
    """Run ``command`` and restart it whenever it exits unasked; return its last status.

    Parameters
    ----------
    command : sequence of str
        The worker command (a child process in this process group).
    env : dict
        Its environment.
    """
    stopping = False
    child: subprocess.Popen | None = None

    def forward(signum, _frame) -> None:
        nonlocal stopping
        stopping = True
        if child is not None and child.poll() is None:
            child.send_signal(signum)

    previous = {s: signal.signal(s, forward) for s in (signal.SIGTERM, signal.SIGINT)}
    backoff = FIRST_BACKOFF_S
    try:
        while True:
            started = time.monotonic()
            child = subprocess.Popen(list(command), env=env)
            code = child.wait()
            if stopping:
                return code
            if time.monotonic() - started >= HEALTHY_RUN_S:
                backoff = FIRST_BACKOFF_S
            print(f"lensprint worker: worker process exited with status {code}; "
                  f"restarting in {backoff:.0f} s", flush=True)
            time.sleep(backoff)
            if stopping:
                return code
            backoff = min(2 * backoff, MAX_BACKOFF_S)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
