"""The lab bench of the end-to-end bridge tests: a virtual robot process, an experiment to run
on it, and readers of what the robot, the journal and the learner say."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from agent.tasks import get_task
from tests import loopback
from tests.servers import ROOT

#: what a loaded machine may abort an episode for: a sensor or the loop starved of CPU
FAULTS = {"imu-stale", "encoder-stale", "missed-deadlines"}


@contextmanager
def virtual_robot(*args: str) -> Iterator[dict[str, str]]:
    """``ephe-agent virtual-robot`` on free ports; its endpoints, once it says it is ready."""
    command = [sys.executable, "-m", "agent", "virtual-robot", "--imu-port", "0"]
    command += ["--camera-port", "0", "--physics-hz", "500", *args]
    proc = subprocess.Popen(
        command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
    )
    try:
        assert proc.stdout is not None
        endpoints: dict[str, str] = json.loads(proc.stdout.readline())
        assert endpoints["ready"]
        yield endpoints
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def create_experiment(url: str, task_id: str, eta0: Sequence[float], n: int) -> dict[str, Any]:
    """One iteration of ``n`` episodes of ``task_id`` around ``eta0`` (σ = 1) with EPHE-AB."""
    task = get_task(task_id)
    body = task.defaults.experiment_body("ephe-ab-mean")
    body.update(eta0=list(eta0), sigma0=[1.0] * len(eta0), n_per_iteration=n, max_iterations=1)
    r = loopback.post(f"{url}/api/experiments", json=body, timeout=10)
    assert r.status_code == 201, r.text
    return r.json()  # type: ignore[no-any-return]


def state(robot: dict[str, str]) -> dict[str, Any]:
    return loopback.get(f"{robot['control']}/state", timeout=5).json()  # type: ignore[no-any-return]


def wait_for(cond: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def journal(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def samples(url: str, eid: int) -> list[dict[str, Any]]:
    r = loopback.get(f"{url}/api/experiments/{eid}/samples", params={"iteration": 0}, timeout=10)
    return r.json()["samples"]  # type: ignore[no-any-return]


def start_bridge(
    url: str, eid: int, robot: dict[str, str], path: Path, *extra: str
) -> subprocess.Popen[str]:
    """``ephe-agent bridge`` on ``robot``, placing it through its ``/place`` and resting 0.2 s;
    its messages go to a file next to the journal (a test that polls the robot while it runs
    must not let a pipe fill up and block it)."""
    with path.with_suffix(".log").open("w") as log:
        return subprocess.Popen(
            [
                sys.executable, "-m", "agent", "bridge",
                "--server", url,
                "--experiment", str(eid),
                "--imu", robot["imu"],
                "--serial", robot["serial"],
                "--journal", str(path),
                "--no-prompt",
                "--place-url", f"{robot['control']}/place",
                "--rest-seconds", "0.2",
                *extra,
            ],
            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=log, text=True,
        )  # fmt: skip


def messages(path: Path) -> str:
    """What the bridge started by :func:`start_bridge` said."""
    return path.with_suffix(".log").read_text()


def finish(proc: subprocess.Popen[str], path: Path, timeout: float = 120) -> str:
    """Wait for the bridge to exit; its messages."""
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise AssertionError(f"the bridge did not finish:\n{messages(path)}") from None
    assert proc.returncode == 0, messages(path)
    return messages(path)


def episodes(path: Path) -> list[dict[str, Any]]:
    return [r for r in journal(path) if r["kind"] == "episode"]
