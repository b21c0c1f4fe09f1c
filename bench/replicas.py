"""The learner on PostgreSQL with 1 and 2 server replicas, beside SQLite, in one run.

    python -m bench.replicas [--seconds 8] [--clients 8] [--batch 1 10]

Starts a PostgreSQL cluster on loopback (``fsync = on``, ``synchronous_commit = on``: every
acknowledged result is committed to disk, as with SQLite's ``synchronous = FULL``), then for
each batch size measures the lease + result round trip of ``bench.server_load``'s clients
against: one server on a fresh SQLite file; one server on PostgreSQL; two servers on one
PostgreSQL database, the clients split between them. Each row gives samples/s, latencies, and
the CPU per round trip of the server processes and of PostgreSQL's, all on the same cores.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench.postgres_cluster import PostgresCluster, find_bindir
from bench.server_load import _client_process, _cpu_seconds, start_server
from ephe.client import LearnerClient
from ephe.client.local_server import free_port
from ephe.contract import experiment_body

ROOT = Path(__file__).resolve().parents[1]


def _descendants(pid: int) -> list[int]:
    """``pid`` and every process below it (PostgreSQL's backends are its postmaster's)."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, todo = [], [pid]
    while todo:
        p = todo.pop()
        found.append(p)
        todo += children.get(p, [])
    return found


def _cpu(pids: list[int]) -> float:
    total = 0.0
    for p in pids:
        try:
            total += _cpu_seconds(p)
        except OSError:  # a backend that ended meanwhile
            continue
    return total


def _experiment(port: int, dim: int, name: str) -> int:
    body = experiment_body(
        name=name, task="bench", method="ephe-ab-mean", param_names=[f"p{i}" for i in range(dim)],
        eta0=[0.0] * dim, sigma0=[1.0] * dim, n_per_iteration=100, seed=1,
    )  # fmt: skip
    with LearnerClient(f"http://127.0.0.1:{port}") as client:
        return int(client.create_experiment(body)["id"])


def measure(
    ports: list[int], clients: int, batch: int, seconds: float, dim: int
) -> dict[str, float]:
    """``clients`` in two client processes, each against one of ``ports`` in turn."""
    eid = _experiment(ports[0], dim, f"replicas {len(ports)} {clients}x{batch}")
    ctx = mp.get_context("spawn")
    queue: Any = ctx.Queue()
    shares = [clients // 2 + clients % 2, clients // 2]
    workers = [
        ctx.Process(
            target=_client_process, args=(ports[i % len(ports)], eid, k, seconds, batch, queue)
        )
        for i, k in enumerate(shares)
        if k
    ]
    for w in workers:
        w.start()
    rows = [x for _ in workers for x in queue.get()]
    for w in workers:
        w.join()
    lease = np.array([r[0] for r in rows]) * 1000
    trip = np.array([r[1] for r in rows]) * 1000
    return {
        "round_trips": len(rows),
        "samples_per_second": sum(r[2] for r in rows) / seconds,
        "lease_p50_ms": float(np.percentile(lease, 50)),
        "lease_p99_ms": float(np.percentile(lease, 99)),
        "round_trip_p99_ms": float(np.percentile(trip, 99)),
    }


def run_config(
    name: str, db: str, replicas: int, postmaster: int | None, args: argparse.Namespace
) -> list[dict[str, Any]]:
    ports = [free_port() for _ in range(replicas)]
    servers = [start_server(p, db) for p in ports]
    rows: list[dict[str, Any]] = []
    try:
        for batch in args.batch:
            server_pids = [s.pid for s in servers]
            pg_pids = [] if postmaster is None else _descendants(postmaster)
            cpu0, pg0 = _cpu(server_pids), _cpu(pg_pids)
            row: dict[str, Any] = {"store": name, "replicas": replicas, "batch": batch}
            row["clients"] = args.clients
            row.update(measure(ports, args.clients, batch, args.seconds, args.dim))
            cpu = _cpu(server_pids) - cpu0
            pg_cpu = 0.0 if postmaster is None else _cpu(_descendants(postmaster)) - pg0
            row["server_cpu_ms_per_round_trip"] = cpu / row["round_trips"] * 1000
            row["database_cpu_ms_per_round_trip"] = pg_cpu / row["round_trips"] * 1000
            rows.append(row)
            print(
                f"{name:10s} {replicas} replica(s) {args.clients:3d} clients × {batch:2d}: "
                f"{row['samples_per_second']:7.0f} samples/s  lease p50 "
                f"{row['lease_p50_ms']:.2f} ms p99 {row['lease_p99_ms']:.1f} ms  round trip "
                f"p99 {row['round_trip_p99_ms']:.1f} ms  CPU per round trip: servers "
                f"{row['server_cpu_ms_per_round_trip']:.2f} ms, PostgreSQL "
                f"{row['database_cpu_ms_per_round_trip']:.2f} ms",
                flush=True,
            )
    finally:
        for s in servers:
            s.terminate()
            s.wait(10)
    return rows


def _postmaster(cluster: PostgresCluster) -> int:
    return int((cluster.data / "postmaster.pid").read_text().split()[0])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--clients", type=int, default=8)
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 10])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--dim", type=int, default=7)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "replicas.json")
    args = ap.parse_args(argv)
    bindir = find_bindir()
    if bindir is None:
        print("bench.replicas: PostgreSQL is not installed (apt-get install postgresql)")
        return 2
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    cluster = PostgresCluster(bindir, fsync=True).start()
    rows: list[dict[str, Any]] = []
    t0 = time.monotonic()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            rows += run_config("sqlite", f"{tmp}/load.sqlite3", 1, None, args)
            pm = _postmaster(cluster)
            rows += run_config("postgresql", cluster.new_database(), 1, pm, args)
            rows += run_config("postgresql", cluster.new_database(), 2, pm, args)
    except subprocess.SubprocessError as e:
        print(f"bench.replicas: {e}", file=sys.stderr)
        return 1
    finally:
        log = (cluster.root / "log").read_text(errors="replace")
        cluster.stop()
    # two replicas' groups may lock two experiments' rows in opposite orders: PostgreSQL
    # then fails one request (503, which clients retry); say how often that happened
    deadlocks = log.count("deadlock detected")
    print(f"PostgreSQL reported {deadlocks} deadlocks", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    report = {"rows": rows, "seconds": time.monotonic() - t0, "deadlocks": deadlocks}
    args.out.write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
