"""The learner, the virtual robot and the bridge on loopback, with short episodes; each link cut.

The virtual robot and the bridge run as their own processes (``ephe-agent virtual-robot``,
``ephe-agent bridge``), as on a lab bench; the learner runs in a thread of the test.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from agent.tasks.balancer_hw import PAPER_THETA
from tests import loopback
from tests.bridge import rig
from tests.bridge.rig import (
    FAULTS,
    finish,
    journal,
    samples,
    start_bridge,
    state,
    virtual_robot,
    wait_for,
)
from tests.servers import ProcessServer, ThreadServer, free_port

pytestmark = [pytest.mark.slow, pytest.mark.realtime, pytest.mark.xdist_group("bridge-realtime")]


@pytest.fixture
def robot() -> Iterator[dict[str, str]]:
    with virtual_robot() as endpoints:
        yield endpoints


def create_experiment(url: str, n: int = 2) -> dict[str, Any]:
    # around the paper's learned θ, so the virtual robot stands up in a short episode
    return rig.create_experiment(url, "balancer-hw", PAPER_THETA, n)


def test_episodes_reach_the_server_with_journal_metrics_and_trajectories(
    live: ThreadServer, robot: dict[str, str], tmp_path: Path
) -> None:
    exp = create_experiment(live.url)
    path = tmp_path / "journal.jsonl"
    bridge = start_bridge(live.url, exp["id"], robot, path, "--episode-seconds", "2")
    err = finish(bridge, path)
    records = journal(path)
    acks = {r["key"]: r for r in records if r["kind"] == "ack"}
    # On a loaded machine a sensor thread may starve past its 50 ms limit: that episode is
    # aborted for the fault, never posted, and its sample run again.
    faults = [r for r in records if r["kind"] == "episode" and r["status"] == "aborted"]
    assert all(f["stop_reason"] in FAULTS and f["key"] not in acks for f in faults), err
    episodes = [r for r in records if r["kind"] == "episode" and r["status"] == "finished"]
    assert len(episodes) == 2, err
    assert all(acks[e["key"]]["outcome"] == "accepted" for e in episodes)
    answered = {s["id"]: s for s in samples(live.url, exp["id"])}
    for e in episodes:
        s = answered[e["sample_id"]]
        assert s["status"] == "answered" and s["return"] == e["return"]
        # the paper's θ stands the virtual robot up within the two seconds
        assert 100 < e["return"] <= 400
        m = e["metrics"]
        assert m["steps"] + m["missed_deadlines"] == 400 and m["stop_reason"] is None
        assert abs(m["period_p50_ms"] - 5.0) < 0.2
        assert m["imu_events"] > 300 and m["encoder_reports"] > 300
        detail = loopback.get(f"{live.url}/api/samples/{s['id']}", timeout=10).json()
        assert detail["metrics"] == m
        traj = detail["trajectory"]
        assert traj["fields"][:3] == ["phi", "phi_dot", "vartheta"] and len(traj["rows"]) >= 16
        phi = [row[0] for row in traj["rows"]]
        # from the bumper (25°) to upright
        assert phi[0] > 0.3 and abs(phi[-1]) < 0.1
    assert loopback.get(f"{live.url}/api/experiments/{exp['id']}").json()["status"] == "finished"


def test_a_stalled_imu_stops_the_motors_and_the_sample_is_run_again(
    live: ThreadServer, robot: dict[str, str], tmp_path: Path
) -> None:
    exp = create_experiment(live.url)
    path = tmp_path / "journal.jsonl"
    bridge = start_bridge(
        live.url, exp["id"], robot, path, "--episode-seconds", "2", "--episodes", "1"
    )
    try:
        wait_for(lambda: state(robot)["driving"], 30, "the episode to start")
        time.sleep(0.5)
        loopback.post(f"{robot['control']}/links", json={"imu": False}, timeout=5)
        # the bridge sees the stale IMU 50 ms later and sends STOP in that tick, well before
        # the board's 100 ms watchdog would
        wait_for(lambda: state(robot)["stopped"], 1.0, "the bridge's STOP")
        s = state(robot)
        assert s["u_left"] == 0 and s["u_right"] == 0 and not s["watchdog_tripped"]
        time.sleep(0.3)
        loopback.post(f"{robot['control']}/links", json={"imu": True}, timeout=5)
        err = finish(bridge, path)
    finally:
        bridge.kill()
    episodes = [r for r in journal(path) if r["kind"] == "episode"]
    assert [e["status"] for e in episodes][-1] == "finished", err
    assert all(e["status"] == "aborted" for e in episodes[:-1]), err
    # the cut's abort (a loaded machine may add fault aborts of its own)
    cut = [e for e in episodes if e["stop_reason"] == "imu-stale"]
    assert cut, err
    aborted, rerun = cut[0], episodes[-1]
    assert aborted["metrics"]["safety_stops"] == 1
    # the STOP is written in the tick that saw the stale IMU, from its wake-up: within a period
    # on a quiet machine (bench.bridge_loop measures it), 5.8 ms seen when other work preempted
    # the tick; the bound is the tick's, far below the board's 100 ms watchdog (not tripped)
    assert aborted["metrics"]["stop_latency_ms"] < 20.0
    assert aborted["metrics"]["imu_age_ms"] > 50.0
    assert {e["sample_id"] for e in episodes} == {rerun["sample_id"]}
    posted = [s for s in samples(live.url, exp["id"]) if s["status"] == "answered"]
    assert [s["return"] for s in posted] == [rerun["return"]]


def test_a_killed_bridge_is_stopped_by_the_boards_watchdog(
    live: ThreadServer, robot: dict[str, str], tmp_path: Path
) -> None:
    exp = create_experiment(live.url)
    bridge = start_bridge(
        live.url, exp["id"], robot, tmp_path / "j.jsonl", "--episode-seconds", "20"
    )
    try:
        wait_for(lambda: state(robot)["driving"], 30, "the episode to start")
        time.sleep(1.0)
        # at 200 Hz about 200 commands went out; a loaded machine may delay the first ones
        assert state(robot)["drives"] > 20
        bridge.send_signal(signal.SIGKILL)
        bridge.wait(5)
        killed = time.monotonic()
        wait_for(lambda: state(robot)["watchdog_tripped"], 1.0, "the watchdog")
        tripped = time.monotonic() - killed
    finally:
        bridge.kill()
        bridge.communicate()
    s = state(robot)
    assert s["u_left"] == 0 and s["u_right"] == 0 and not s["driving"]
    assert s["watchdog_trips"] == 1 and s["watchdog_ms"] == 100
    assert tripped < 0.5


def test_an_episode_outlives_a_server_outage_in_the_journal(
    robot: dict[str, str], tmp_path: Path
) -> None:
    port = free_port()
    server = ProcessServer(tmp_path / "db.sqlite3", port=port).start()
    path = tmp_path / "journal.jsonl"
    try:
        exp = create_experiment(server.url)
        bridge = start_bridge(
            server.url, exp["id"], robot, path, "--episode-seconds", "2", "--episodes", "1"
        )
        try:
            wait_for(lambda: state(robot)["driving"], 30, "the episode to start")
            server.kill9()
            wait_for(lambda: any(r["kind"] == "episode" for r in journal(path)), 10, "the journal")
            time.sleep(0.5)
            records = journal(path)
            assert [r["kind"] for r in records] == ["episode"]  # journaled, not yet posted
            server = ProcessServer(tmp_path / "db.sqlite3", port=port).start()
            err = finish(bridge, path)
        finally:
            bridge.kill()
        records = [r for r in journal(path) if r["kind"] == "ack" or r["status"] == "finished"]
        assert [r["kind"] for r in records] == ["episode", "ack"], err
        assert records[1]["outcome"] == "accepted" and records[1]["key"] == records[0]["key"]
        posted = [s for s in samples(server.url, exp["id"]) if s["status"] == "answered"]
        assert [(s["id"], s["return"]) for s in posted] == [
            (records[0]["sample_id"], records[0]["return"])
        ]
    finally:
        server.stop()
