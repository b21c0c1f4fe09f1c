"""Bad-sensor campaign: absurd, NaN and frozen values injected into virtual-robot episodes.

A learner, a virtual robot (``ephe-agent virtual-robot``) and a bridge (``ephe-agent bridge``)
run as their own processes on loopback; the bridge runs 2 s standing-task episodes around the
paper's θ. Into episodes chosen at random, at a random moment, the campaign makes one sensor
report what it cannot (``POST /faults``): the gyroscope or the accelerometer a huge value, NaN,
or its last values frozen; the encoders a jump of a million counts, or a board clock that
stands still. Each fault must stop the motors in the control tick that sees it, the episode be
journaled as faulted and never posted, and the next episode run normally.

Counts: ``requests`` episodes the bridge ran; ``faults`` faults injected into a running
episode; ``errors`` faults whose episode was not stopped as faulted by the first control tick
that ran after the bad value came (however late a loaded machine woke that tick), plus
episodes with a fault that were posted;
``lost`` posted episodes the learner does not have; ``recover_s`` the longest time from a
fault's end to the next episode driving the wheels.
"""

from __future__ import annotations

import json
import random
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx

from bench.chaos.report import Campaign
from bench.chaos.server_process import ROOT, Served
from ephe.subprocesses import end

#: (sensor, mode, value) of the faults drawn from
FAULTS: tuple[tuple[str, str, float], ...] = (
    ("gyroscope", "value", 1e10),
    ("gyroscope", "value", -500.0),
    ("gyroscope", "nan", 0.0),
    ("gyroscope", "freeze", 0.0),
    ("accelerometer", "value", 1e6),
    ("accelerometer", "nan", 0.0),
    ("accelerometer", "freeze", 0.0),
    ("encoder", "value", 1e6),
    ("encoder", "freeze", 0.0),
)
EPISODE_SECONDS = 2.0
SEED = 7


@dataclass(frozen=True)
class Injection:
    sensor: str
    mode: str
    at: float  # wall time (s) of the injection
    ends: float  # wall time its values end
    #: the virtual robot's placement count of the episode after it (of its own if none came)
    placed: int
    recover_s: float | None  # from its end to the next episode driving the wheels


@contextmanager
def _process(command: list[str], log: Path) -> Iterator[subprocess.Popen[str]]:
    with log.open("w") as out:
        proc = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=out, text=True)
    try:
        yield proc
    finally:
        end(proc, grace=15.0)


def _experiment(url: str) -> int:
    from agent.tasks import get_task
    from agent.tasks.balancer_hw import PAPER_THETA

    task = get_task("balancer-hw")
    body = task.defaults.experiment_body(
        "ephe-ab-mean", name="chaos sensor", n_per_iteration=500, max_iterations=1
    )
    body["eta0"], body["sigma0"] = list(PAPER_THETA), [1.0] * len(PAPER_THETA)
    r = httpx.post(f"{url}/api/experiments", json=body, timeout=10)
    r.raise_for_status()
    return int(r.json()["id"])


def _state(control: str) -> dict[str, Any]:
    try:
        answer: dict[str, Any] = httpx.get(f"{control}/state", timeout=2).json()
    except httpx.HTTPError:
        return {}
    return answer


def _until(cond: Any, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return False


def _episodes(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            record = json.loads(line)
        except ValueError:
            continue
        if isinstance(record, dict):
            out.append(record)
    return out


def _started(control: str, after: int) -> int | None:
    """The placement count of the next episode to drive the wheels after placement ``after``
    (each episode is placed first), or None if none does within 20 s."""
    placed: list[int] = []

    def driving() -> bool:
        s = _state(control)
        placed[:] = [int(s.get("placed", -1))]
        return bool(s.get("driving")) and placed[0] > after

    return placed[0] if _until(driving, 20) else None


def _inject(control: str, path: Path, rng: random.Random, after: int) -> Injection | None:
    """Wait for a new episode to drive, inject one fault into its first second (a frozen
    stream is seen 0.25 s after it starts), wait for the next episode to drive."""
    placed = _started(control, after)
    if placed is None:
        return None
    time.sleep(rng.uniform(0.2, 0.7))
    s = _state(control)
    if not s.get("driving") or s.get("placed") != placed:
        return None  # that episode ended already (a stale sensor on a loaded machine)
    sensor, mode, value = rng.choice(FAULTS)
    seconds = 0.6 if mode == "freeze" else 0.4
    body = {"sensor": sensor, "mode": mode, "value": value, "seconds": seconds}
    at = time.time()
    httpx.post(f"{control}/faults", json=body, timeout=5).raise_for_status()
    ends = at + seconds
    n = len(_episodes(path))
    _until(lambda: len(_episodes(path)) > n, 15)
    following = _started(control, placed)
    recover = None if following is None else time.time() - ends
    return Injection(sensor, mode, at, ends, following or placed, recover)


def _judge(injections: list[Injection], path: Path, url: str) -> tuple[int, int, int, list[float]]:
    """(errors, wrongly posted, lost, stop ages) of the campaign's journal."""
    records = _episodes(path)
    episodes = [r for r in records if r.get("kind") == "episode"]
    accepted = {r["key"] for r in records if r.get("kind") == "ack" and r["outcome"] == "accepted"}
    errors = wrongly = 0
    ages: list[float] = []
    for inj in injections:
        hit = next((e for e in episodes if e["wall_time"] >= inj.at), None)
        if hit is None:
            errors += 1
            continue
        m = hit["metrics"]
        if hit["key"] in accepted:
            wrongly += 1
        elif hit["status"] == "faulted":
            ages.append(float(m.get("fault_age_ms") or 0.0))
            if not (m.get("stop_latency_ms") or 0.0) < 5.0 or m.get("ticks_after_fault") != 0:
                errors += 1
        elif hit["status"] != "aborted":  # aborted first for a stale sensor: stopped anyway
            errors += 1
    lost = 0
    with httpx.Client(base_url=url, timeout=10) as http:
        for e in episodes:
            if e["key"] in accepted:
                s = http.get(f"/api/samples/{e['sample_id']}").json()
                lost += s.get("return") != e["return"]
    return errors + wrongly, wrongly, lost, ages


def run(budget_s: float, workdir: Path) -> Campaign:
    served = Served(workdir / "db.sqlite3")
    served.start()
    rng = random.Random(SEED)
    path = workdir / "journal.jsonl"
    injections: list[Injection] = []
    robot_cmd = [sys.executable, "-m", "agent", "virtual-robot", "--imu-port", "0"]
    robot_cmd += ["--camera-port", "0", "--physics-hz", "500"]
    try:
        with _process(robot_cmd, workdir / "robot.log") as robot:
            assert robot.stdout is not None
            ends = json.loads(robot.stdout.readline())
            eid = _experiment(served.url)
            bridge_cmd = [sys.executable, "-m", "agent", "bridge", "--server", served.url]
            bridge_cmd += ["--experiment", str(eid), "--imu", ends["imu"]]
            bridge_cmd += ["--serial", ends["serial"], "--journal", str(path), "--no-prompt"]
            bridge_cmd += ["--place-url", f"{ends['control']}/place", "--rest-seconds", "0.2"]
            bridge_cmd += ["--episode-seconds", str(EPISODE_SECONDS), "--quiet"]
            deadline = time.monotonic() + max(3.0, budget_s - 15.0)
            with _process(bridge_cmd, workdir / "bridge.log"):
                after = -1
                while time.monotonic() < deadline:
                    inj = _inject(ends["control"], path, rng, after)
                    if inj is not None:
                        injections.append(inj)
                        after = inj.placed
        errors, wrongly, lost, ages = _judge(injections, path, served.url)
    finally:
        served.stop()
    ran = sum(1 for r in _episodes(path) if r.get("kind") == "episode")
    recover = [i.recover_s for i in injections if i.recover_s is not None]
    kinds = sorted({f"{i.sensor}/{i.mode}" for i in injections})
    note = (
        f"{len(injections)} faults ({', '.join(kinds)}); {len(ages)} stopped as faulted "
        f"(the others aborted first for a stale sensor), each by the first tick after the fault, "
        f"fault to stop at most {max(ages, default=0.0):.1f} ms; {wrongly} posted"
    )
    return Campaign(
        "sensor", ran, len(injections), errors, lost, max(recover) if recover else None, note
    )
