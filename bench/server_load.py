"""Learner throughput over HTTP on loopback, beside Optuna's ask+tell on SQLite.

    python -m bench.server_load [--clients 1 8 32] [--batch 1 10] [--seconds 10] [--dim 7]
                                [--no-reference] [--no-optuna] [--server-root DIR]

Starts ``ephe-server`` as its own process on a fresh SQLite file (synchronous=FULL: every
acknowledged result is on disk), then runs C concurrent clients, each a keep-alive HTTP
connection doing lease + post round trips, spread over two client processes: with batch 1 a
lease of one sample and its result on ``POST /api/samples/{id}/result`` (the contract's finest
grain), with batch B a lease of B samples and their results in one ``POST /api/results`` (what
the sim worker does). Reports samples per second, p50/p99 latency of the lease and of the
whole round trip, and the server process's CPU time per round trip (from /proc). With batch 1
each row is followed by the same clients against the bare FastAPI reference
(:mod:`bench.bare_app`: the same two requests, parsed and answered with no work), and the
learner's rate is given as a share of that reference's. In the same
run it measures Optuna's ask+tell rate on SQLite storage for the same dimension, with one
process and with eight processes sharing the file.

The experiment is created and the server's health awaited through ``ephe.client``; the
measured loop speaks the same JSON (``ephe.contract``'s lease and result types) over the
standard library's ``http.client``: the load generator shares the two cores with the server,
and the lighter its CPU per request, the more of the figure is the server's.
"""

from __future__ import annotations

import argparse
import http.client
import json
import multiprocessing as mp
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np

from ephe.client import LearnerClient, RetryPolicy
from ephe.contract import LeaseAnswer, ResultItem, experiment_body

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _request(
    conn: http.client.HTTPConnection, path: str, body: object, key: str | None = None
) -> Any:
    """POST ``body``; ``key``: its Idempotency-Key (``ephe.client`` sends one per lease)."""
    headers = {"Content-Type": "application/json"}
    if key is not None:
        headers["Idempotency-Key"] = key
    conn.request("POST", path, json.dumps(body), headers)
    resp = conn.getresponse()
    data = resp.read()
    if resp.status >= 400:
        raise RuntimeError(f"{path}: {resp.status} {data[:200]!r}")
    return json.loads(data)


def _client_loop(
    port: int, eid: int, name: str, until: float, batch: int, out: list[tuple[float, float, int]]
) -> None:
    """Lease ``batch`` samples, then post their returns: one by one on the per-sample route
        (batch 1), or all in one request on /api/results (what the sim worker does). Each lease
    carries an Idempotency-Key, as ``ephe.client``'s do."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    while time.perf_counter() < until:
        t0 = time.perf_counter()
        lease: LeaseAnswer = _request(
            conn,
            f"/api/experiments/{eid}/samples",
            {"count": batch, "agent": name},
            key=uuid.uuid4().hex,
        )
        t1 = time.perf_counter()
        samples = lease["samples"]
        if not samples:
            time.sleep(0.001)
            continue
        rets = [-float(np.sum(np.square(s["theta"]))) for s in samples]
        if batch == 1:
            _request(conn, f"/api/samples/{samples[0]['id']}/result", {"return": rets[0]})
        else:
            results: list[ResultItem] = [
                {"sample_id": s["id"], "return": r} for s, r in zip(samples, rets, strict=True)
            ]
            _request(conn, "/api/results", {"results": results})
        t2 = time.perf_counter()
        out.append((t1 - t0, t2 - t0, len(samples)))
    conn.close()


def _client_process(
    port: int, eid: int, clients: int, seconds: float, batch: int, queue: Any
) -> None:
    # Many client threads share one GIL: hand it over often, or a thread whose answer has
    # arrived waits out other threads' 5 ms slices and the latency measured is the client's.
    sys.setswitchinterval(0.0002)
    until = time.perf_counter() + seconds
    results: list[list[tuple[float, float, int]]] = [[] for _ in range(clients)]
    threads = [
        threading.Thread(
            target=_client_loop, args=(port, eid, f"c{os.getpid()}-{i}", until, batch, r)
        )
        for i, r in enumerate(results)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    queue.put([x for r in results for x in r])


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far, from /proc (Linux)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def measure_server(
    port: int, clients: int, seconds: float, dim: int, batch: int = 1, create: bool = True
) -> dict[str, float]:
    """``create=False``: against the bare reference, which has no experiments to create."""
    body = experiment_body(
        name=f"load {clients}x{batch}",
        task="bench",
        method="ephe-ab-mean",
        param_names=[f"p{i}" for i in range(dim)],
        eta0=[0.0] * dim,
        sigma0=[1.0] * dim,
        n_per_iteration=100,
        seed=1,
    )
    experiment_id = 1
    if create:
        with LearnerClient(f"http://127.0.0.1:{port}") as client:
            experiment_id = client.create_experiment(body)["id"]
    procs = min(2, clients)
    shares = [clients // procs + (1 if i < clients % procs else 0) for i in range(procs)]
    queue: Any = mp.get_context("spawn").Queue()
    ctx = mp.get_context("spawn")
    workers = [
        ctx.Process(target=_client_process, args=(port, experiment_id, k, seconds, batch, queue))
        for k in shares
    ]
    t0 = time.perf_counter()
    for w in workers:
        w.start()
    samples = [x for _ in workers for x in queue.get()]
    for w in workers:
        w.join()
    elapsed = time.perf_counter() - t0
    lease_lat = np.array([s[0] for s in samples]) * 1000
    trip_lat = np.array([s[1] for s in samples]) * 1000
    return {
        "clients": clients,
        "batch": batch,
        "round_trips": len(samples),
        "samples": sum(s[2] for s in samples),
        "seconds": elapsed,
        "round_trips_per_second": len(samples) / seconds,
        "samples_per_second": sum(s[2] for s in samples) / seconds,
        "lease_p50_ms": float(np.percentile(lease_lat, 50)),
        "lease_p99_ms": float(np.percentile(lease_lat, 99)),
        "round_trip_p50_ms": float(np.percentile(trip_lat, 50)),
        "round_trip_p99_ms": float(np.percentile(trip_lat, 99)),
    }


def _optuna_worker(storage: str, study: str, dim: int, seconds: float, queue: Any) -> None:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    s = optuna.load_study(study_name=study, storage=storage)
    n = 0
    until = time.perf_counter() + seconds
    while time.perf_counter() < until:
        trial = s.ask()
        x = [trial.suggest_float(f"p{i}", -5, 5) for i in range(dim)]
        s.tell(trial, float(sum(v * v for v in x)))
        n += 1
    queue.put(n)


def measure_optuna(processes: int, dim: int, seconds: float, workdir: Path) -> dict[str, float]:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = f"sqlite:///{workdir / f'optuna-{processes}.db'}"
    name = f"bench-{processes}"
    optuna.create_study(study_name=name, storage=storage, direction="minimize")
    ctx = mp.get_context("spawn")
    queue: Any = ctx.Queue()
    procs = [
        ctx.Process(target=_optuna_worker, args=(storage, name, dim, seconds, queue))
        for _ in range(processes)
    ]
    for p in procs:
        p.start()
    total = sum(queue.get() for _ in procs)
    for p in procs:
        p.join()
    return {"processes": processes, "trials": total, "trials_per_second": total / seconds}


def write_rows(out: Path, root: Path, rows: list[dict[str, Any]]) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"server_root": str(root), "rows": rows}, indent=2))
    print(f"wrote {out}")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--clients", type=int, nargs="+", default=[1, 8, 32])
    ap.add_argument(
        "--batch",
        type=int,
        nargs="+",
        default=[1, 10],
        help="samples per lease; above 1 their results go in one /api/results request",
    )
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--dim", type=int, default=7)
    ap.add_argument("--optuna-seconds", type=float, default=10.0)
    ap.add_argument("--no-optuna", action="store_true")
    ap.add_argument(
        "--no-reference", action="store_true", help="no bare FastAPI reference (bench.bare_app)"
    )
    ap.add_argument(
        "--server-root", type=Path, default=ROOT, help="run ephe-server from this source tree"
    )
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "server_load.json")
    return ap.parse_args(argv)


def start_server(port: int, db: str, root: Path = ROOT) -> subprocess.Popen[bytes]:
    """``ephe-server`` on ``port`` with a fresh SQLite file, once it answers /healthz; from
    the source tree ``root`` (another commit's, to compare)."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(root)}
    command = [sys.executable, "-m", "server", "--port", str(port), "--db", db]
    server = subprocess.Popen([*command, "--log-level", "warning"], cwd=root, env=env)
    # Connection refusals are repeated within the budget until the server listens.
    with LearnerClient(f"http://127.0.0.1:{port}", retry=RetryPolicy(budget=30.0)) as client:
        client.health()
    return server


def start_reference(port: int) -> subprocess.Popen[bytes]:
    """The bare FastAPI reference (``bench.bare_app``) on ``port``, once it answers."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    command = [sys.executable, "-m", "bench.bare_app", "--port", str(port)]
    reference = subprocess.Popen(command, cwd=ROOT, env=env)
    with LearnerClient(f"http://127.0.0.1:{port}", retry=RetryPolicy(budget=30.0)) as client:
        client.health()
    return reference


def _measured(
    name: str,
    proc: subprocess.Popen[bytes],
    port: int,
    args: argparse.Namespace,
    shape: tuple[int, int],
) -> dict[str, Any]:
    """One (clients, batch) row against ``proc``, with its CPU per round trip."""
    clients, batch = shape
    cpu0 = _cpu_seconds(proc.pid)
    row: dict[str, Any] = dict(
        measure_server(port, clients, args.seconds, args.dim, batch, create=name == "ephe-lab")
    )
    cpu = _cpu_seconds(proc.pid) - cpu0
    row["server"] = name
    row["server_cores"] = cpu / row["seconds"]
    row["server_cpu_ms_per_round_trip"] = cpu / row["round_trips"] * 1000
    print(
        f"{name:13s} {clients:3d} clients × {batch:2d}: "
        f"{row['samples_per_second']:8.0f} samples/s"
        f"  lease p50 {row['lease_p50_ms']:.2f} ms p99 {row['lease_p99_ms']:.2f} ms"
        f"  round trip p50 {row['round_trip_p50_ms']:.2f} ms"
        f" p99 {row['round_trip_p99_ms']:.2f} ms"
        f"  server CPU {row['server_cpu_ms_per_round_trip']:.2f} ms per round trip"
        f" ({row['server_cores']:.2f} cores)",
        flush=True,
    )
    return row


def server_rounds(args: argparse.Namespace, tmp: str) -> list[dict[str, Any]]:
    """One row per (batch, clients) against one server process; for batch 1, the bare
    reference right after it with the same clients, and the learner's share of its rate."""
    port, bare_port = _free_port(), _free_port()
    server = start_server(port, f"{tmp}/load.sqlite3", args.server_root)
    reference = None if args.no_reference else start_reference(bare_port)
    rows: list[dict[str, Any]] = []
    try:
        for shape in ((c, b) for b in args.batch for c in args.clients):
            row = _measured("ephe-lab", server, port, args, shape)
            rows.append(row)
            if reference is None or shape[1] != 1:
                continue
            bare = _measured("bare FastAPI", reference, bare_port, args, shape)
            rows.append(bare)
            row["share_of_bare"] = row["round_trips_per_second"] / bare["round_trips_per_second"]
            print(f"  ephe-lab at {row['share_of_bare']:.0%} of the bare route's rate", flush=True)
    finally:
        for proc in (server, reference):
            if proc is not None:
                proc.terminate()
                proc.wait(10)
    return rows


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    report: dict[str, Any] = {"dim": args.dim, "server": [], "optuna": []}
    with tempfile.TemporaryDirectory() as tmp:
        report["server"] = server_rounds(args, tmp)
        if not args.no_optuna:
            for procs in (1, 8):
                row = measure_optuna(procs, args.dim, args.optuna_seconds, Path(tmp))
                report["optuna"].append(row)
                print(
                    f"optuna    {procs:3d} processes: {row['trials_per_second']:8.1f} ask+tell/s",
                    flush=True,
                )
    if report["optuna"] and report["server"]:
        optuna8 = report["optuna"][-1]["trials_per_second"]
        for row in report["server"]:
            row["times_optuna_8"] = row["samples_per_second"] / optuna8
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
