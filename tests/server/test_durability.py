"""kill -9 at any moment, restart on the same file: no acknowledged result is lost, and the
experiment continues with the same η, σ and random stream as a run that was never killed."""

from __future__ import annotations

import random
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests import loopback
from tests.servers import ProcessServer, experiment_body

N = 10
ITERATIONS = 30


def reward(theta: list[float]) -> float:
    """A deterministic return, so two runs with the same θ sequence have the same history."""
    return 100.0 - sum((t - 1.0) ** 2 for t in theta)


def drive(url: str, eid: int, acked: dict[int, float], stop: threading.Event) -> None:
    """Lease and post until told to stop or the server dies; record every acknowledged post."""
    with httpx.Client(base_url=url, timeout=5) as c:
        while not stop.is_set():
            try:
                r = c.post(f"/api/experiments/{eid}/samples", json={"count": 2, "agent": "d"})
                lease = r.json()
                if lease["next"] == "stop":
                    return
                if lease["next"] == "wait":
                    # samples leased before a kill come back when their short lease expires
                    time.sleep(min(lease["retry_after"], 0.1))
                for s in lease["samples"]:
                    ret = reward(s["theta"])
                    a = c.post(f"/api/samples/{s['id']}/result", json={"return": ret})
                    if a.status_code == 200:
                        acked[s["id"]] = ret
            except (httpx.TransportError, ValueError):
                return


def run_to_end(url: str, eid: int) -> None:
    stop = threading.Event()
    drive(url, eid, {}, stop)


def history(url: str, eid: int) -> list[dict[str, Any]]:
    return loopback.get(f"{url}/api/experiments/{eid}/history", timeout=5).json()  # type: ignore[no-any-return]


@pytest.mark.slow
def test_kill_9_loses_nothing_and_continues_the_same_stream(tmp_path: Path) -> None:
    body = experiment_body(
        method="ephe-ab-mean",
        n_per_iteration=N,
        max_iterations=ITERATIONS,
        seed=1234,
        lease_seconds=0.5,
    )

    # A reference run that is never killed.
    ref = ProcessServer(tmp_path / "ref.sqlite3").start()
    try:
        eid = loopback.post(f"{ref.url}/api/experiments", json=body, timeout=5).json()["id"]
        run_to_end(ref.url, eid)
        expected = history(ref.url, eid)
    finally:
        ref.stop()
    assert len(expected) == ITERATIONS

    # The same experiment, killed with SIGKILL at random moments while an agent is posting.
    db = tmp_path / "killed.sqlite3"
    rnd = random.Random(5)
    server = ProcessServer(db).start()
    eid = loopback.post(f"{server.url}/api/experiments", json=body, timeout=5).json()["id"]
    acked: dict[int, float] = {}
    kills = 0
    try:
        while True:
            stop = threading.Event()
            t = threading.Thread(target=drive, args=(server.url, eid, acked, stop))
            t.start()
            t.join(rnd.uniform(0.05, 0.3))
            finished = not t.is_alive()
            if finished:
                break
            server.kill9()
            kills += 1
            stop.set()
            t.join(10)
            # every acknowledged result survives the kill
            server = ProcessServer(db, port=server.port).start()
            for sid, ret in acked.items():
                s = loopback.get(f"{server.url}/api/samples/{sid}", timeout=5).json()
                assert s["return"] == ret, f"acknowledged result of sample {sid} lost"
            if kills >= 6:
                break
        run_to_end(server.url, eid)
        got = history(server.url, eid)
    finally:
        server.stop()
    assert kills >= 1

    def strip(h: list[dict[str, Any]]) -> list[dict[str, Any]]:
        return [{k: v for k, v in e.items() if k != "finished_at"} for e in h]

    # the same θ sequence, the same returns, hence bit-identical η and σ at every iteration
    assert strip(got) == strip(expected)


def test_sigterm_stops_the_server_while_an_event_stream_is_open(tmp_path: Path) -> None:
    server = ProcessServer(tmp_path / "s.sqlite3").start()
    try:
        with (
            httpx.Client(base_url=server.url, timeout=10) as c,
            c.stream("GET", "/api/events") as stream,
        ):
            assert stream.status_code == 200
            assert server.proc is not None
            t0 = time.monotonic()
            server.proc.terminate()
            # uvicorn shuts down, then re-raises the signal it caught: -SIGTERM is a clean exit
            assert server.proc.wait(15) in (0, -15)
            assert time.monotonic() - t0 < 10
    finally:
        server.stop()
