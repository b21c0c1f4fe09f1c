"""kill -9 campaign: random kills of the server under several clients and a sim worker.

Clients lease θ on a seeded experiment, answer ``R(θ) = exp(-|θ - 1|²)`` and keep every result
the server acknowledged (200). The server is killed with SIGKILL at random moments and started
again on the same file and port; clients retry through the outage. Afterwards every
acknowledged result must be on record with its return (``lost`` counts those that are not),
and the θ stream must equal an uninterrupted replay: a fresh server, the same seed and the same
returns give the same θ for every sample of every finished iteration.
"""

from __future__ import annotations

import math
import os
import random
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

from bench.chaos.report import Campaign
from bench.chaos.server_process import NO_TOKEN, ROOT, Served
from ephe.subprocesses import end

CLIENTS = 4
N = 8
SEED = 11
DIM = 3


def experiment_body(**changes: Any) -> dict[str, Any]:
    """The campaigns' experiment: a seeded ``DIM``-parameter search, N per iteration."""
    body: dict[str, Any] = {
        "name": "chaos kill9",
        "task": "chaos-quadratic",
        "method": "ephe-ab-mean",
        "param_names": [f"x{i}" for i in range(DIM)],
        "eta0": [0.0] * DIM,
        "sigma0": [1.0] * DIM,
        "n_per_iteration": N,
        "seed": SEED,
    }
    return body | changes


def reward(theta: list[float]) -> float:
    return math.exp(-sum((t - 1.0) ** 2 for t in theta))


@dataclass
class Tally:
    requests: int = 0
    errors: int = 0
    acked: dict[int, float] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)


def call(http: httpx.Client, tally: Tally, stop: threading.Event, path: str, body: Any) -> Any:
    """POST until answered (through outages); the JSON of a 200, None for a 4xx or a stop."""
    while not stop.is_set():
        with tally.lock:
            tally.requests += 1
        try:
            r = http.post(path, json=body)
        except httpx.TransportError:
            time.sleep(0.05)
            continue
        if r.status_code == 200:
            return r.json()
        if r.status_code >= 500:
            with tally.lock:
                tally.errors += 1
            time.sleep(0.05)
            continue
        return None
    return None


def client(url: str, eid: int, name: str, tally: Tally, stop: threading.Event) -> None:
    with httpx.Client(base_url=url, timeout=10) as http:
        while not stop.is_set():
            lease = call(
                http,
                tally,
                stop,
                f"/api/experiments/{eid}/samples",
                {"agent": name, "count": 2, "wait": 1},
            )
            if lease is None or lease["next"] == "stop":
                return
            for s in lease["samples"]:
                ret = reward(s["theta"])
                if call(http, tally, stop, f"/api/samples/{s['id']}/result", {"return": ret}):
                    with tally.lock:
                        tally.acked[s["id"]] = ret


def sim_worker(url: str, workdir: Path) -> subprocess.Popen[bytes]:
    cmd = [
        sys.executable,
        "-m",
        "agent",
        "run",
        "--task",
        "pendulum",
        "--method",
        "ephe-ab-mean",
        "--name",
        "chaos sim",
        "--seed",
        "5",
        "--server",
        url,
        "--quiet",
    ]
    log = (workdir / "sim.log").open("ab")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=log)


def kill_loop(served: Served, until: float, rng: random.Random) -> tuple[int, float]:
    """Kill and restart at random moments until ``until``; (kills, worst seconds to recover)."""
    kills, worst = 0, 0.0
    while time.monotonic() + 1.0 < until:
        time.sleep(rng.uniform(0.5, 3.0))
        served.kill9()
        kills += 1
        worst = max(worst, served.start().started_in)
    return kills, worst


def lost_results(url: str, acked: dict[int, float]) -> int:
    lost = 0
    with httpx.Client(base_url=url, timeout=10) as http:
        for sid, ret in acked.items():
            if http.get(f"/api/samples/{sid}").json().get("return") != ret:
                lost += 1
    return lost


def thetas(http: httpx.Client, eid: int, iterations: int) -> list[list[list[float]]]:
    out = []
    for it in range(iterations):
        page = http.get(f"/api/experiments/{eid}/samples", params={"iteration": it}).json()
        out.append([s["theta"] for s in page["samples"]])
    return out


def replay_matches(url: str, eid: int, workdir: Path) -> tuple[bool, int]:
    """Replay the finished iterations on a fresh server; (θ streams equal, iterations)."""
    with httpx.Client(base_url=url, timeout=10) as http:
        done = int(http.get(f"/api/experiments/{eid}").json()["iteration"])
        seen = thetas(http, eid, done)
    fresh = Served(workdir / "replay.sqlite3", env=NO_TOKEN)
    fresh.start()
    try:
        with httpx.Client(base_url=fresh.url, timeout=10) as http:
            rid = http.post("/api/experiments", json=experiment_body()).json()["id"]
            for _ in range(done):
                lease = http.post(
                    f"/api/experiments/{rid}/samples", json={"agent": "replay", "count": N}
                ).json()
                for s in lease["samples"]:
                    http.post(f"/api/samples/{s['id']}/result", json={"return": reward(s["theta"])})
            return thetas(http, rid, done) == seen, done
    finally:
        fresh.stop()


def run(budget_s: float, workdir: Path) -> Campaign:
    rng = random.Random(SEED)
    served = Served(workdir / "kill9.sqlite3", env=NO_TOKEN)
    cold = served.start().started_in  # the reference: a start with no clients and no recovery to do
    eid = httpx.post(f"{served.url}/api/experiments", json=experiment_body(), timeout=10).json()[
        "id"
    ]
    tally, stop = Tally(), threading.Event()
    workers = [
        threading.Thread(target=client, args=(served.url, eid, f"c{i}", tally, stop))
        for i in range(CLIENTS)
    ]
    for w in workers:
        w.start()
    sim = sim_worker(served.url, workdir)
    try:
        kills, worst = kill_loop(served, time.monotonic() + budget_s * 0.75, rng)
    finally:
        stop.set()
        for w in workers:
            w.join(30)
        end(sim, grace=15.0, sig=signal.SIGINT)
    try:
        lost = lost_results(served.url, tally.acked)
        same, iterations = replay_matches(served.url, eid, workdir)
    finally:
        served.stop()
    note = (
        f"{len(tally.acked)} results acknowledged, {iterations} iterations; θ stream "
        + ("equals" if same else "DIFFERS FROM")
        + f" an uninterrupted replay; a cold start took {cold:.1f} s"
    )
    return Campaign(
        "kill9", tally.requests, kills, tally.errors + (0 if same else 1), lost, worst, note
    )
