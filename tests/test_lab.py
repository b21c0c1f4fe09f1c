"""The README's first command: the whole lab starts, works, stops cleanly on Ctrl-C with its
SQLite file intact, and resumes where it stopped."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from ephe.contract import DEFAULT_METHOD
from tests import loopback
from tests.servers import ROOT, free_port


def experiments(url: str) -> list[dict[str, Any]]:
    return loopback.get(f"{url}/api/experiments", timeout=5).json()  # type: ignore[no-any-return]


def start_lab(port: int, dash: int, tmp: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [
            sys.executable,
            "scripts/lab.py",
            "--port",
            str(port),
            "--dashboard-port",
            str(dash),
            "--db",
            str(tmp / "lab.sqlite3"),
            "--logs",
            str(tmp / "logs"),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
    )


def wait_for(check: Any, seconds: float, what: str) -> Any:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            value = check()
            if value:
                return value
        except (httpx.HTTPError, ValueError, KeyError):
            pass
        time.sleep(0.25)
    raise AssertionError(f"timed out waiting for {what}")


def children_of(pid: int) -> list[int]:
    out = subprocess.run(
        ["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True, check=False
    )
    return [int(p) for p in out.stdout.split()]


@pytest.mark.slow
@pytest.mark.timeout(900)  # above the 630 s its own bounded waits add up to
def test_lab_runs_stops_cleanly_and_resumes(tmp_path: Path) -> None:
    port, dash = free_port(), free_port()
    url = f"http://127.0.0.1:{port}"
    lab = start_lab(port, dash, tmp_path)
    try:
        exps = wait_for(lambda: len(experiments(url)) == 4 and experiments(url), 90, "4 demos")
        assert {(e["task"], e["method"]) for e in exps} == {
            ("cartpole", DEFAULT_METHOD),
            ("cartpole", "ephe-ab-mean"),
            ("cartpole", "pgpe"),
            ("balancer", DEFAULT_METHOD),
        }
        wait_for(lambda: all(e["iteration"] >= 1 for e in experiments(url)), 120, "progress")
        page = wait_for(lambda: loopback.get(f"http://127.0.0.1:{dash}", timeout=5), 60, "page")
        assert page.status_code == 200
        children = children_of(lab.pid)
        assert len(children) == 6  # server, four workers, dashboard
        before = {e["id"]: e["iteration"] for e in experiments(url)}
        lab.send_signal(signal.SIGINT)
        out, _ = lab.communicate(timeout=90)
    finally:
        if lab.poll() is None:
            lab.kill()
    assert lab.returncode == 0, out
    assert "stopped" in out
    for pid in children:  # every process it started is gone
        assert (
            not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text()
        )
    db = sqlite3.connect(tmp_path / "lab.sqlite3")
    assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    db.close()

    again = start_lab(port, dash, tmp_path)
    try:
        wait_for(lambda: experiments(url), 60, "the server again")
        resumed = experiments(url)
        assert sorted(e["id"] for e in resumed) == sorted(before)  # no new experiments
        for e in resumed:
            assert e["iteration"] >= before[e["id"]]
        wait_for(
            lambda: any(e["iteration"] > before[e["id"]] for e in experiments(url)),
            120,
            "an experiment to continue",
        )
        again.send_signal(signal.SIGINT)
        again.communicate(timeout=90)
    finally:
        if again.poll() is None:
            again.kill()
    assert again.returncode == 0
