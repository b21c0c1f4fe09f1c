"""Lease latency of one experiment while other experiments run expensive updates.

    python -m bench.update_stall [--seconds 8] [--heavy 2] [--dim 256] [--server-root DIR]

Starts ``ephe-server`` on a fresh SQLite file. A probe client leases one sample of a cheap
experiment (ephe-ab-mean, 7 parameters) and posts its result, again and again, and records
each lease's latency. Meanwhile ``--heavy`` drivers each run a CMA-ES experiment at dimension
``--dim`` with N = 8, posting every iteration's results in one request, so that each of their
requests ends in an update (pycma's tell and ask at dimension 256 take 0.1-1 s here). The
first row is the probe alone (the reference of the same run), the second beside the heavy
updates. The third is the probe's lease + result round trips while the server creates its
first CMA-ES experiment at ``--dim`` (the method's start, and the import of its library,
which takes a second or more). ``--server-root`` runs the server from another source tree
(to compare commits).
"""

from __future__ import annotations

import argparse
import http.client
import multiprocessing as mp
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from bench.server_load import ROOT, _free_port, _request, start_server, write_rows
from ephe.subprocesses import end


def experiment_body(method: str, dim: int, n: int) -> dict[str, Any]:
    """A seeded experiment of ``method`` over ``dim`` parameters, ``n`` per iteration."""
    return {
        "name": f"{method} {dim}",
        "task": "bench",
        "method": method,
        "param_names": [f"p{i}" for i in range(dim)],
        "eta0": [0.0] * dim,
        "sigma0": [1.0] * dim,
        "n_per_iteration": n,
        "seed": 1,
    }


def _spread(prefix: str, ms: Any) -> dict[str, float]:
    """p50, p99 and max of the times ``ms`` (in ms), named with ``prefix``."""
    return {
        f"{prefix}_p50_ms": float(np.percentile(ms, 50)),
        f"{prefix}_p99_ms": float(np.percentile(ms, 99)),
        f"{prefix}_max_ms": float(np.max(ms)),
    }


def _experiment(port: int, method: str, dim: int, n: int) -> int:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    body = experiment_body(method, dim, n)
    eid = int(_request(conn, "/api/experiments", body)["id"])
    conn.close()
    return eid


def _heavy_driver(port: int, eid: int, seconds: float, queue: Any) -> None:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
    until = time.perf_counter() + seconds
    updates = 0
    while time.perf_counter() < until:
        lease = _request(conn, f"/api/experiments/{eid}/samples", {"count": 8, "agent": "heavy"})
        results = [
            {"sample_id": s["id"], "return": -float(np.sum(np.square(s["theta"])))}
            for s in lease["samples"]
        ]
        if results:
            answer = _request(conn, "/api/results", {"results": results})
            updates += sum(bool(r.get("completed_iteration")) for r in answer["results"])
    queue.put(updates)


def _probe(port: int, eid: int, seconds: float) -> list[float]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
    until = time.perf_counter() + seconds
    latencies = []
    while time.perf_counter() < until:
        t0 = time.perf_counter()
        lease = _request(conn, f"/api/experiments/{eid}/samples", {"count": 1, "agent": "probe"})
        latencies.append(time.perf_counter() - t0)
        for s in lease["samples"]:
            _request(conn, f"/api/samples/{s['id']}/result", {"return": 1.0 + s["index"]})
    return latencies


def measure(root: Path, heavy: int, dim: int, seconds: float) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        port = _free_port()
        server = start_server(port, str(Path(tmp) / "stall.sqlite3"), root)
        try:
            probe_id = _experiment(port, "ephe-ab-mean", 7, 100)
            heavy_ids = [_experiment(port, "cma-es", dim, 8) for _ in range(heavy)]
            ctx = mp.get_context("spawn")
            queue: Any = ctx.Queue()
            drivers = [
                ctx.Process(target=_heavy_driver, args=(port, eid, seconds, queue))
                for eid in heavy_ids
            ]
            for d in drivers:
                d.start()
            if drivers:
                time.sleep(1.0)  # the drivers' first updates are under way
            latencies = np.array(_probe(port, probe_id, seconds)) * 1000
            updates = sum(queue.get(timeout=180) for _ in drivers)
            for d in drivers:
                d.join(60)
        finally:
            end(server, grace=10.0)
    return {
        "heavy_experiments": heavy,
        "dim": dim,
        "heavy_updates": updates,
        "leases": int(latencies.size),
        **_spread("lease", latencies),
    }


def _round_trips(port: int, eid: int, until: Callable[[], bool]) -> list[float]:
    """The probe's lease + result round trips (a result waits for the writer too)."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
    took = []
    while not until():
        t0 = time.perf_counter()
        lease = _request(conn, f"/api/experiments/{eid}/samples", {"count": 1, "agent": "probe"})
        for s in lease["samples"]:
            _request(conn, f"/api/samples/{s['id']}/result", {"return": 1.0 + s["index"]})
        took.append(time.perf_counter() - t0)
    return took


def measure_creation(root: Path, dim: int) -> dict[str, Any]:
    """The probe's round trips over the creation of the server's first CMA-ES experiment."""
    with tempfile.TemporaryDirectory() as tmp:
        port = _free_port()
        server = start_server(port, str(Path(tmp) / "create.sqlite3"), root)
        try:
            probe_id = _experiment(port, "ephe-ab-mean", 7, 100)
            created = threading.Event()

            def create() -> None:
                time.sleep(0.5)  # the probe is under way
                _experiment(port, "cma-es", dim, 8)
                created.set()

            creator = threading.Thread(target=create)
            creator.start()
            t0 = time.perf_counter()
            latencies = _round_trips(
                port, probe_id, lambda: created.is_set() and time.perf_counter() - t0 > 1.0
            )
            creator.join()
            took = time.perf_counter() - t0 - 0.5
        finally:
            end(server, grace=10.0)
    ms = np.array(latencies) * 1000
    return {
        "heavy_experiments": 0,
        "dim": dim,
        "created_within_s": took,
        "leases": int(ms.size),
        **_spread("round_trip", ms),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--heavy", type=int, default=2)
    ap.add_argument("--dim", type=int, default=256)
    ap.add_argument("--server-root", type=Path, default=ROOT)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "update_stall.json")
    args = ap.parse_args(argv)
    rows = []
    for heavy in (0, args.heavy):
        row = measure(args.server_root, heavy, args.dim, args.seconds)
        rows.append(row)
        print(
            f"probe lease beside {heavy} cma-es experiments at dim {args.dim}: "
            f"p50 {row['lease_p50_ms']:.1f} ms  p99 {row['lease_p99_ms']:.1f} ms  "
            f"max {row['lease_max_ms']:.1f} ms  ({row['leases']} leases, "
            f"{row['heavy_updates']} updates)",
            flush=True,
        )
    row = measure_creation(args.server_root, args.dim)
    rows.append(row)
    print(
        f"probe lease while the first cma-es experiment at dim {args.dim} is created "
        f"(within {row['created_within_s']:.2f} s): lease + result p50 "
        f"{row['round_trip_p50_ms']:.1f} ms  p99 {row['round_trip_p99_ms']:.1f} ms  "
        f"max {row['round_trip_max_ms']:.1f} ms  ({row['leases']} round trips)",
        flush=True,
    )
    write_rows(args.out, args.server_root, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
