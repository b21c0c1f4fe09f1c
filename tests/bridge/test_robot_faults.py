"""The robot's parts as they fail and behave: absurd sensor values (issue 11, item 1), a serial
device that goes away and comes back (item 3), a phone streaming at SensorServer's default 5 Hz
(issue 14). The virtual robot and the bridge run as their own processes, as on a lab bench."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path
from typing import Any

import pytest

from agent.tasks.balancer_hw import PAPER_THETA
from tests import loopback
from tests.bridge import rig
from tests.bridge.rig import (
    FAULTS,
    episodes,
    finish,
    journal,
    samples,
    start_bridge,
    state,
    virtual_robot,
    wait_for,
)
from tests.bridge.rig import messages as log
from tests.servers import ThreadServer, free_port

pytestmark = [pytest.mark.slow, pytest.mark.realtime, pytest.mark.xdist_group("bridge-realtime")]


def bridge(
    url: str, exp: dict[str, Any], robot: dict[str, str], path: Path, *extra: str
) -> subprocess.Popen[str]:
    return start_bridge(url, exp["id"], robot, path, "--episode-seconds", "2", *extra)


def started(robot: dict[str, str], after: int) -> bool:
    """An episode placed after placement ``after`` drives the wheels."""
    s = state(robot)
    return bool(s["driving"] and s["placed"] > after)


def inject_into_an_episode(robot: dict[str, str], tries: int = 6) -> bool:
    """The issue's fault, 1e10 rad/s for 1.5 s, 0.3 s into an episode that is still running
    then; True once one was hit and the bridge's STOP (not the watchdog) came."""
    placed = -1
    for _ in range(tries):
        wait_for(lambda last=placed: started(robot, last), 60, "an episode to start")
        placed = state(robot)["placed"]
        time.sleep(0.3)
        s = state(robot)
        if not (s["driving"] and s["placed"] == placed):
            continue  # that episode ended already (a starved sensor on a loaded machine)
        fault = {"sensor": "gyroscope", "mode": "value", "value": 1e10, "seconds": 1.5}
        loopback.post(f"{robot['control']}/faults", json=fault, timeout=5).raise_for_status()
        # the bridge's STOP, long before the tilt-runaway rule or the watchdog
        wait_for(lambda: state(robot)["stopped"], 0.5, "the bridge's STOP")
        s = state(robot)
        assert s["u_left"] == 0 and s["u_right"] == 0 and not s["watchdog_tripped"]
        return True
    return False


def test_a_gyroscope_reading_1e10_stops_the_motors_in_the_tick_that_sees_it(
    live: ThreadServer, tmp_path: Path
) -> None:
    exp = rig.create_experiment(live.url, "balancer-hw", PAPER_THETA, 2)
    path = tmp_path / "journal.jsonl"
    with virtual_robot() as robot:
        # two samples: room to try again if the machine's load ends the chosen episode first
        proc = bridge(live.url, exp, robot, path, "--episodes", "2")
        try:
            assert inject_into_an_episode(robot), log(path)
            err = finish(proc, path, 120)
        finally:
            proc.kill()
    records = episodes(path)
    acked = {r["key"] for r in journal(path) if r["kind"] == "ack"}
    faulted = [r for r in records if r["status"] == "faulted"]
    assert [r["stop_reason"] for r in faulted] == ["imu-implausible"], err
    m = faulted[0]["metrics"]
    # the first tick after the bad event stopped (no tick ran on it), and sent the stop within
    # that tick; at 200 Hz that is within 5 ms of the event unless the machine woke it late
    assert "1e+10" in m["fault"] and m["ticks_after_fault"] == 0, m
    assert 0.0 <= m["fault_age_ms"] < 5.0 + 5.0 * m["missed_deadlines"] + 5.0, m
    assert m["stop_latency_ms"] < 5.0 and m["safety_stops"] == 1
    assert faulted[0]["key"] not in acked  # journaled, never posted
    # the sample ran again, normally: the filter was not corrupted by the bad values
    after = records[records.index(faulted[0]) + 1 :]
    rerun = next(r for r in after if r["status"] == "finished")
    assert rerun["stop_reason"] is None, err
    assert rerun["sample_id"] == faulted[0]["sample_id"] and 100 < rerun["return"] <= 400
    others = [r for r in records if r["status"] not in ("finished", "faulted")]
    assert all(r["status"] == "aborted" and r["stop_reason"] in FAULTS for r in others), err
    answered = {s["id"]: s["return"] for s in samples(live.url, exp["id"])}
    assert answered[rerun["sample_id"]] == rerun["return"]
    assert "episode faulted (imu-implausible" in err


def test_the_bridge_reopens_the_serial_port_when_the_robot_comes_back(
    live: ThreadServer, tmp_path: Path
) -> None:
    exp = rig.create_experiment(live.url, "balancer-hw", PAPER_THETA, 2)
    path = tmp_path / "journal.jsonl"
    link = tmp_path / "motor-board"
    ports = ["--imu-port", str(free_port()), "--camera-port", str(free_port())]
    ports += ["--serial-link", str(link)]
    with virtual_robot(*ports) as robot:
        proc = bridge(live.url, exp, {**robot, "serial": str(link)}, path, "--episodes", "2")
        wait_for(lambda: any(r["status"] == "finished" for r in episodes(path)), 60, "episode 1")
    # the robot is gone (its pty closed); a new one comes up behind the same path
    wait_for(lambda: "waiting for it to come back" in log(path), 10, "the bridge to notice")
    try:
        with virtual_robot(*ports):
            err = finish(proc, path, 90)
    finally:
        proc.kill()
    assert f"lost the motor board on {link}" in err
    assert f"reopened the motor board on {link}" in err
    finished = [r for r in episodes(path) if r["status"] == "finished"]
    assert len(finished) == 2, err
    posted = [s for s in samples(live.url, exp["id"]) if s["status"] == "answered"]
    assert sorted(s["return"] for s in posted) == sorted(r["return"] for r in finished)


def test_a_phone_streaming_at_sensorservers_default_rate_is_refused(
    live: ThreadServer, tmp_path: Path
) -> None:
    exp = rig.create_experiment(live.url, "balancer-hw", PAPER_THETA, 2)
    path = tmp_path / "journal.jsonl"
    with virtual_robot("--imu-hz", "5") as robot:
        proc = bridge(live.url, exp, robot, path)
        proc.wait(60)
    err = log(path)
    assert proc.returncode == 1, err
    assert "cannot open the robot: the phone sends gyroscope events at 5" in err
    assert "set the sampling rate to 5000 µs" in err and "200000 µs, is 5 Hz" in err
    assert "motor board v" not in err  # refused before the board was touched
    assert not path.exists()
