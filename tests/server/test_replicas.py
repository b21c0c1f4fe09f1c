"""Two server processes on one PostgreSQL database, with agents on both at once.

No sample is leased to two agents while its lease lives, every iteration is updated exactly
once whichever replica receives its last result, a subscriber on one replica sees what the
other accepted, and a ``kill -9`` of one replica in the middle of a run loses no acknowledged
result: the run ends on the other.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import psycopg
import pytest

from bench.postgres_cluster import PostgresCluster
from tests import loopback
from tests.servers import ProcessServer, experiment_body

N = 6
ITERATIONS = 8


def reward(theta: list[float]) -> float:
    return 100.0 - sum((t - 1.0) ** 2 for t in theta)


@pytest.fixture
def replicas(
    postgres_cluster: PostgresCluster, tmp_path: Path
) -> Iterator[tuple[str, list[ProcessServer]]]:
    url = postgres_cluster.new_database()
    servers = [ProcessServer(tmp_path / "replica", database=url) for _ in range(2)]
    try:
        # started side by side: each start is mostly imports, on its own core
        starting = [threading.Thread(target=s.start) for s in servers]
        for t in starting:
            t.start()
        for t in starting:
            t.join(180)
        assert all(s.proc is not None and s.proc.poll() is None for s in servers)
        yield url, servers
    finally:
        for s in servers:
            s.stop()


def drive(
    urls: list[str],
    eid: int,
    agent: str,
    acked: dict[int, float],
    leased: list[tuple[str, int]],
) -> None:
    """Lease from the first replica that answers, post each result to the next one (so results
    cross replicas), until the experiment stops; record leases and acknowledged results."""
    clients = [httpx.Client(base_url=u, timeout=10) for u in urls]
    turn = 0
    try:
        while True:
            c = clients[turn % len(clients)]
            turn += 1
            try:
                # a long poll, not a sleep: the other replica's update wakes it (events)
                r = c.post(
                    f"/api/experiments/{eid}/samples",
                    json={"count": 2, "agent": agent, "wait": 1.0},
                )
            except httpx.TransportError:
                continue  # that replica is gone: the next one serves
            lease = r.json()
            if lease["next"] == "stop":
                return
            for s in lease["samples"]:
                leased.append((agent, s["id"]))
                _post(clients, turn, s, acked)
    finally:
        for c in clients:
            c.close()


def _post(
    clients: list[httpx.Client], turn: int, s: dict[str, Any], acked: dict[int, float]
) -> None:
    ret = reward(s["theta"])
    for k in range(len(clients)):
        try:
            a = clients[(turn + k) % len(clients)].post(
                f"/api/samples/{s['id']}/result", json={"return": ret}
            )
        except httpx.TransportError:
            continue
        if a.status_code == 200:
            acked[s["id"]] = ret
        return


def run_agents(urls: list[str], eid: int, n: int) -> tuple[dict[int, float], list[tuple[str, int]]]:
    acked: dict[int, float] = {}
    leased: list[tuple[str, int]] = []
    threads = [
        threading.Thread(
            target=drive, args=(urls[i % 2 :] + urls[: i % 2], eid, f"a{i}", acked, leased)
        )
        for i in range(n)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not any(t.is_alive() for t in threads)
    return acked, leased


def updates(url: str, eid: int, opened: threading.Event) -> Iterator[dict[str, Any]]:
    """The update events of ``eid`` on replica ``url``'s stream, as they come."""
    with httpx.stream(
        "GET", f"{url}/api/events", params={"experiment": eid, "kinds": "update"}, timeout=60
    ) as r:
        opened.set()
        kind = ""
        for line in r.iter_lines():
            if line.startswith("event: "):
                kind = line[7:]
            elif line.startswith("data: ") and kind == "update":
                yield json.loads(line[6:])


def create(url: str, lease_seconds: float) -> int:
    body = experiment_body(
        n_per_iteration=N, max_iterations=ITERATIONS, lease_seconds=lease_seconds
    )
    return int(loopback.post(f"{url}/api/experiments", json=body, timeout=10).json()["id"])


def watch(target: Any, *args: Any) -> threading.Thread:
    """``target(*args, opened)`` in a thread, once its stream is open."""
    opened = threading.Event()
    thread = threading.Thread(target=target, args=(*args, opened))
    thread.start()
    assert opened.wait(10)
    return thread


def stored(url: str, eid: int) -> tuple[dict[int, float | None], list[int], list[int]]:
    """(sample id → stored return, iterations updated in order, lease counts) of ``eid``."""
    with psycopg.connect(url) as conn:
        returns = dict(
            conn.execute("SELECT id, return FROM samples WHERE experiment_id = %s", (eid,))
        )
        updated = [
            r[0]
            for r in conn.execute(
                "SELECT iteration FROM updates WHERE experiment_id = %s ORDER BY iteration",
                (eid,),
            )
        ]
        counts = [
            r[0]
            for r in conn.execute(
                "SELECT lease_count FROM samples WHERE experiment_id = %s AND return IS NOT NULL",
                (eid,),
            )
        ]
    return returns, updated, counts


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_two_replicas_lease_each_sample_once_and_update_each_iteration_once(
    replicas: tuple[str, list[ProcessServer]],
) -> None:
    url, servers = replicas
    urls = [s.url for s in servers]
    eid = create(urls[1], 60)
    seen: list[dict[str, Any]] = []

    def collect(opened: threading.Event) -> None:
        for event in updates(urls[0], eid, opened):
            seen.append(event)
            if len(seen) == ITERATIONS:
                return

    watcher = watch(collect)
    acked, leased = run_agents(urls, eid, 4)
    watcher.join(30)
    returns, updated, counts = stored(url, eid)
    # leases live 60 s and nobody died: each answered sample was handed out exactly once
    ids = [sid for _, sid in leased]
    assert len(ids) == len(set(ids)) and set(counts) == {1}
    assert updated == list(range(ITERATIONS))  # one update per iteration, none missing
    assert {sid: returns[sid] for sid in acked} == acked
    # replica 0's subscriber saw every update, whichever replica made it
    assert [e["update"]["iteration"] for e in seen] == list(range(ITERATIONS))
    history = loopback.get(f"{urls[0]}/api/experiments/{eid}/history", timeout=10).json()
    assert [h["iteration"] for h in history] == updated


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_kill_9_of_one_replica_mid_run_loses_no_acknowledged_result(
    replicas: tuple[str, list[ProcessServer]],
) -> None:
    url, servers = replicas
    urls = [s.url for s in servers]
    # short leases: what the killed replica had handed out comes back to the living one
    eid = create(urls[0], 1.5)
    killed = threading.Event()

    def kill_when_half_done(opened: threading.Event) -> None:
        for event in updates(urls[0], eid, opened):
            if event["update"]["iteration"] >= 2:
                servers[1].kill9()
                killed.set()
                return

    killer = watch(kill_when_half_done)
    acked, _ = run_agents(urls, eid, 4)
    killer.join(10)
    assert killed.is_set()
    returns, updated, _ = stored(url, eid)
    assert {sid: returns[sid] for sid in acked} == acked  # nothing acknowledged was lost
    assert updated == list(range(ITERATIONS))
    exp = loopback.get(f"{urls[0]}/api/experiments/{eid}", timeout=10).json()
    assert exp["status"] == "finished" and exp["iteration"] == ITERATIONS
