"""``ephe-agent bridge`` refuses, before touching the robot, what it cannot run."""

from __future__ import annotations

import subprocess
import sys

import pytest

from agent.tasks import get_task
from tests import loopback
from tests.servers import ROOT, ThreadServer


def create(url: str, task: str, n_params: int) -> int:
    approach = get_task("approach")
    body = approach.defaults.experiment_body("ephe-ab-mean")
    body.update(
        task=task,
        param_names=[f"p{i}" for i in range(n_params)],
        eta0=[0.0] * n_params,
        sigma0=[1.0] * n_params,
    )
    r = loopback.post(f"{url}/api/experiments", json=body, timeout=10)
    assert r.status_code == 201, r.text
    return int(r.json()["id"])


def bridge(url: str, eid: int, *extra: str) -> subprocess.CompletedProcess[str]:
    # No robot at these addresses: the refusal must come before the bridge opens anything.
    return subprocess.run(
        [
            sys.executable, "-m", "agent", "bridge", "--server", url, "--experiment", str(eid),
            "--imu", "ws://127.0.0.1:9", "--serial", "/nonexistent/tty", *extra,
        ],
        cwd=ROOT, capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip


@pytest.mark.parametrize(("task", "n", "takes"), [("approach", 5, 14), ("balancer-hw", 14, 5)])
def test_an_experiment_whose_theta_does_not_fit_is_refused(
    live: ThreadServer, task: str, n: int, takes: int
) -> None:
    eid = create(live.url, task, n)
    out = bridge(live.url, eid, "--camera", "0")
    assert out.returncode == 2
    assert f"experiment {eid} has {n} parameters" in out.stderr
    assert f"task '{task}' takes θ of {takes}" in out.stderr
    assert "cannot open the robot" not in out.stderr


def test_the_approach_task_needs_a_camera(live: ThreadServer) -> None:
    eid = create(live.url, "approach", 14)
    out = bridge(live.url, eid)
    assert out.returncode == 2
    assert "task 'approach' needs the camera: pass --camera 0" in out.stderr


def test_a_bad_colour_range_is_refused(live: ThreadServer) -> None:
    eid = create(live.url, "approach", 14)
    out = bridge(live.url, eid, "--camera", "0", "--camera-hsv", "170", "190", "100", "60")
    assert out.returncode == 2
    assert "hue_high must be in [0, 180), got 190" in out.stderr
