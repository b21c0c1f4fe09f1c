"""Ending a child process: politely first, then surely.

Every program that starts another (the local learner of :mod:`ephe.client.optimize`, the
benchmarks' servers and workers) ends it the same way: a signal it handles (SIGTERM, or SIGINT
for a worker that finishes its episode on it), a grace period to flush and close, and SIGKILL
only when that runs out, so that nothing is left running and nothing is killed that would have
finished.
"""

from __future__ import annotations

import signal
import subprocess
from typing import Any


def end(proc: subprocess.Popen[Any], grace: float = 10.0, sig: int = signal.SIGTERM) -> int:
    """Send ``sig`` to ``proc`` unless it has exited, wait up to ``grace`` s, then SIGKILL;
    its exit status.
    """
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            return proc.wait(grace)
        except subprocess.TimeoutExpired:
            proc.kill()
    return proc.wait()
