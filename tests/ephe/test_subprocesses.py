"""A child is ended by its signal when it heeds it, by SIGKILL when it does not."""

from __future__ import annotations

import signal
import subprocess
import sys

from ephe.subprocesses import end

READY = "import signal, sys, time\n{setup}\nprint('ready', flush=True)\ntime.sleep(60)\n"


def child(setup: str = "") -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [sys.executable, "-c", READY.format(setup=setup)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None and proc.stdout.readline() == "ready\n"  # handlers are set
    return proc


def test_a_child_that_heeds_the_signal_ends_by_it_and_again_is_a_no_op() -> None:
    proc = child()
    assert end(proc, grace=10.0) == -signal.SIGTERM
    assert end(proc, grace=10.0) == -signal.SIGTERM


def test_a_child_that_ignores_the_signal_is_killed_when_the_grace_runs_out() -> None:
    proc = child("signal.signal(signal.SIGTERM, signal.SIG_IGN)")
    assert end(proc, grace=0.2) == -signal.SIGKILL


def test_the_signal_is_the_callers_and_a_clean_exit_is_its_status() -> None:
    proc = child("signal.signal(signal.SIGINT, lambda *a: sys.exit(3))")
    assert end(proc, grace=10.0, sig=signal.SIGINT) == 3
