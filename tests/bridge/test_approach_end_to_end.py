"""The approach task on loopback: the learner, the virtual robot in the approach world and the
bridge with its camera, in short episodes from the hand-tuned θ; the camera cut; the D ≤ 1 stop.

As in test_end_to_end.py, the virtual robot (``rig.virtual_robot``) and the bridge run as their
own processes and the learner in a thread of the test.
"""

from __future__ import annotations

import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from agent.tasks import get_task
from agent.tasks.approach import HAND_THETA, START_POSITIONS, start_index
from agent.tasks.base import SimTask, rollout
from tests import loopback
from tests.bridge import rig
from tests.bridge.rig import (
    FAULTS,
    episodes,
    finish,
    messages,
    samples,
    start_bridge,
    state,
    virtual_robot,
    wait_for,
)
from tests.servers import ThreadServer

#: a loaded machine may also starve the camera's reader past its 200 ms
APPROACH_FAULTS = FAULTS | {"camera-stale"}

pytestmark = [pytest.mark.slow, pytest.mark.realtime, pytest.mark.xdist_group("bridge-realtime")]


@pytest.fixture
def robot() -> Iterator[dict[str, str]]:
    # 160×120 frames: a quarter of the renderer's work, which on a shared two-core machine
    # otherwise adds many fault aborts (test_virtual_robot.py checks the 320×240 view)
    with virtual_robot("--task", "approach", "--camera-width", "160") as endpoints:
        assert endpoints["task"] == "approach"
        yield endpoints


def create_experiment(url: str, n: int) -> dict[str, Any]:
    # the hand-tuned θ, which stands up and finds the target within a second or two
    return rig.create_experiment(url, "approach", HAND_THETA, n)


def bridge(
    live: ThreadServer, exp: dict[str, Any], robot: dict[str, str], path: Path, *extra: str
) -> subprocess.Popen[str]:
    """``ephe-agent bridge`` with the camera."""
    return start_bridge(live.url, exp["id"], robot, path, "--camera", robot["camera"], *extra)


def simulated_returns(steps: int) -> dict[str, float]:
    """The simulated task's mean return of the hand-tuned θ from X1 and X2 (four seeds each)."""
    task = get_task("approach")
    assert isinstance(task, SimTask)
    out = {}
    for episode, start in ((0, "X1"), (5, "X2")):
        r = rollout(
            task.id, task.model, task.policy, np.tile(HAND_THETA, (4, 1)), np.arange(4),
            episodes=np.full(4, episode), max_steps=steps,
        )  # fmt: skip
        out[start] = float(r.returns.mean())
    return out


def label(index: int) -> str:
    return START_POSITIONS[int(start_index(np.array([index]))[0])].label


def test_approach_episodes_follow_the_start_schedule_and_see_the_target(
    live: ThreadServer, robot: dict[str, str], tmp_path: Path
) -> None:
    exp = create_experiment(live.url, 6)
    path = tmp_path / "journal.jsonl"
    err = finish(bridge(live, exp, robot, path, "--episode-seconds", "1.2"), path, timeout=180)
    records = episodes(path)
    faults = [r for r in records if r["status"] == "aborted"]
    assert all(f["stop_reason"] in APPROACH_FAULTS for f in faults), err
    done = [r for r in records if r["status"] == "finished"]
    assert sorted(r["index"] for r in done) == list(range(6)), err
    # Before every episode (a rerun too) the robot was placed at its index's start: X1 for the
    # first five episodes of the iteration, X2 for the sixth.
    placed = [p["start"] for p in state(robot)["placements"]]
    assert placed == [label(r["index"]) for r in records]
    assert [label(i) for i in range(6)] == ["X1"] * 5 + ["X2"]
    for r in records:
        assert r["metrics"]["start"] == label(r["index"])
        assert r["trajectory"]["meta"]["start"] == label(r["index"])
    answered = {s["id"]: s for s in samples(live.url, exp["id"])}
    simulated = simulated_returns(240)
    for r in done:
        s = answered[r["sample_id"]]
        assert s["status"] == "answered" and s["return"] == r["return"]
        m = r["metrics"]
        assert m["steps"] + m["missed_deadlines"] == 240 and m["stop_reason"] is None
        # The camera link is used: frames arrive, each held for the ticks in between.
        assert m["camera_frames"] > 15
        traj = r["trajectory"]
        assert traj["fields"][-3:] == ["c_x", "D", "visible"]
        rows = np.array(traj["rows"])
        seen = rows[:, -1] == 1.0
        assert seen.any(), r["index"]
        assert np.all(rows[~seen, -2] == 15.0)  # the invisible rule
    # What the robot earns is the simulation's only when the machine kept real time: a loop
    # that missed deadlines (a slow phase of a shared machine: then the virtual robot's physics
    # and camera threads are late too) controls worse, measured at 18-167 against 188.
    clean = [r for r in done if r["metrics"]["missed_deadlines"] == 0]
    for r in clean:
        m = r["metrics"]
        rows = np.array(r["trajectory"]["rows"])
        seen = rows[:, -1] == 1.0
        assert 25.0 < m["camera_interval_p50_ms"] < 40.0  # ~33 frames a second
        # The robot earns what the simulated task earns from that start in the same time.
        want = simulated[label(r["index"])]
        assert abs(r["return"] - want) < 0.15 * want + 10.0, (r["index"], r["return"], want)
        if r["index"] < 5:
            # From X1 (0.2 m): standing up it backs away from the target, seeing it at D ≈ 2–8.
            assert m["visible_fraction"] > 0.5
            D = rows[seen, -2]
            assert D.min() > 1.0 and 2.0 < np.median(D) < 8.0
            upright = np.abs(rows[:, 0]) < np.radians(20.0)
            assert upright[-10:].all()  # balancing at the end
    assert loopback.get(f"{live.url}/api/experiments/{exp['id']}").json()["status"] == "finished"
    if not clean:
        missed = [r["metrics"]["missed_deadlines"] for r in done]
        pytest.skip(f"the machine kept the 200 Hz loop in none of the episodes (missed {missed})")


def act_in_each_episode(
    proc: subprocess.Popen[str],
    path: Path,
    robot: dict[str, str],
    after: float,
    action: Callable[[], None],
    done: Callable[[], bool],
) -> None:
    """While the bridge runs, ``after`` s into each episode call ``action`` until ``done``.

    The bridge places the robot before every episode, so the placements count the episodes; a
    fault abort a loaded machine adds before the action reruns the sample, which gets the
    action in its turn.
    """
    acted: set[int] = set()
    since: dict[int, float] = {}
    deadline = time.monotonic() + 150
    while proc.poll() is None:
        assert time.monotonic() < deadline, f"the bridge did not finish:\n{messages(path)}"
        s = state(robot)
        episode = s["placed"]
        running = s["driving"] and episode not in acted and not done()
        if running and time.monotonic() - since.setdefault(episode, time.monotonic()) >= after:
            action()
            acted.update({episode, state(robot)["placed"]})
        time.sleep(0.02)


def test_a_cut_camera_link_stops_the_motors_and_the_sample_is_run_again(
    live: ThreadServer, robot: dict[str, str], tmp_path: Path
) -> None:
    exp = create_experiment(live.url, 2)
    path = tmp_path / "journal.jsonl"
    proc = bridge(live, exp, robot, path, "--episode-seconds", "2", "--episodes", "1")

    def cut() -> None:
        loopback.post(f"{robot['control']}/links", json={"camera": False}, timeout=5)
        try:
            # 200 ms without a frame: the bridge sends STOP in that tick, before the watchdog
            wait_for(lambda: state(robot)["stopped"], 1.5, "the bridge's STOP")
            s = state(robot)
            assert s["u_left"] == 0 and s["u_right"] == 0 and not s["watchdog_tripped"]
            time.sleep(0.3)
            assert state(robot)["camera_frames"] == s["camera_frames"]  # no frame while cut
        finally:
            loopback.post(f"{robot['control']}/links", json={"camera": True}, timeout=5)

    def stale() -> bool:
        return any(r["stop_reason"] == "camera-stale" for r in episodes(path))

    try:
        act_in_each_episode(proc, path, robot, 0.4, cut, stale)
        err = finish(proc, path)
    finally:
        proc.kill()
    records = episodes(path)
    assert [r["status"] for r in records][-1] == "finished", err
    assert all(r["status"] == "aborted" for r in records[:-1]), err
    assert all(r["stop_reason"] in APPROACH_FAULTS for r in records[:-1]), err
    cut_abort, rerun = next(r for r in records if r["stop_reason"] == "camera-stale"), records[-1]
    m = cut_abort["metrics"]
    assert m["safety_stops"] == 1 and m["stop_latency_ms"] < 5.0
    assert m["camera_age_ms"] > 200.0 and m["camera_frames"] > 5
    assert {r["sample_id"] for r in records} == {rerun["sample_id"]}
    assert rerun["metrics"]["camera_frames"] > 30  # the link is back
    posted = [s for s in samples(live.url, exp["id"]) if s["status"] == "answered"]
    assert [s["return"] for s in posted] == [rerun["return"]]


def test_placed_right_in_front_of_the_target_the_robot_stops_at_D_1(
    live: ThreadServer, robot: dict[str, str], tmp_path: Path
) -> None:
    exp = create_experiment(live.url, 2)
    path = tmp_path / "journal.jsonl"
    proc = bridge(live, exp, robot, path, "--episode-seconds", "5", "--episodes", "1")

    def in_front() -> None:
        # Balancing 1 s into the episode, put upright and at rest 8 cm from the ball: D ≈ 0.8.
        body = {"px": -0.08, "py": 0.0, "psi": 0.0, "phi": 0.0}
        loopback.post(f"{robot['control']}/place", json=body, timeout=5)

    try:
        act_in_each_episode(proc, path, robot, 1.0, in_front, lambda: False)
        err = finish(proc, path)
    finally:
        proc.kill()
    records = episodes(path)
    assert all(r["stop_reason"] in APPROACH_FAULTS for r in records[:-1]), err
    close = records[-1]
    assert close["status"] == "finished" and close["stop_reason"] == "target-too-close", err
    m = close["metrics"]
    # stopped in the tick that first saw a frame with D ≤ 1; its return counted and posted
    assert m["camera_D"] <= 1.0 and m["camera_visible"] == 1.0
    assert m["stop_latency_ms"] < 5.0 and m["camera_age_ms"] < 100.0
    assert 1.0 < m["seconds"] < 4.0
    s = state(robot)
    assert s["stopped"] and not s["watchdog_tripped"]
    posted = [s for s in samples(live.url, exp["id"]) if s["status"] == "answered"]
    assert [(p["id"], p["return"]) for p in posted] == [(close["sample_id"], close["return"])]
