"""The export of a large experiment: its speed, the server's memory, and what others wait.

    python -m bench.export_size [--samples 100000] [--dim 7] [--n 1000]

Fills a fresh store with one experiment of ``--samples`` answered samples (``--n`` per
iteration, ``--dim`` parameters, written straight into the store), starts ``ephe-server`` on
it and, while a probe reads ``GET /api/experiments/{id}`` again and again, downloads:

- the reference: every sample the way a client got them before the export, iteration by
  iteration through ``GET /api/experiments/{id}/samples`` (pages of 1,000);
- the CSV export of the samples, streamed; and the JSON Lines export of everything.

Each row: seconds, MB received, the server's peak resident memory so far (VmHWM) and the
probe's slowest answer meanwhile. The reference row is measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import httpx
import numpy as np

from bench.chaos.server_process import Served
from server.learner import ExperimentSpec, Learner
from server.store import Store


def fill(db: Path, samples: int, dim: int, n: int) -> int:
    """One experiment with ``samples`` answered samples in ``samples // n`` iterations."""
    store = Store.open(db, synchronous="NORMAL")
    names = [f"k{i}" for i in range(dim)]
    spec = ExperimentSpec("big", "bench", "ephe-ab-mean", names, [0.0] * dim, [1.0] * dim, n)
    eid = Learner(store).create_experiment(spec).row.id
    rng = np.random.default_rng(1)
    with store.write() as tx:
        tx.conn.execute("DELETE FROM samples WHERE experiment_id = ?", (eid,))
        for it in range(samples // n):
            theta = rng.normal(size=(n, dim)).round(6)
            tx.conn.executemany(
                "INSERT INTO samples (experiment_id, iteration, idx, theta, lease_agent, "
                "leased_at, lease_expires_at, lease_count, return, agent, metrics, answered_at) "
                "VALUES (?, ?, ?, ?, 'sim', 1.0, 2.0, 1, ?, 'sim', '{\"steps\":1000}', 1.5)",
                [(eid, it, i, json.dumps(theta[i].tolist()), float(i)) for i in range(n)],
            )
    store.close()
    return int(eid)


def peak_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def timed(url: str, pid: int, eid: int, fetch: Callable[[httpx.Client], int]) -> dict[str, float]:
    slowest = [0.0]
    done = threading.Event()

    def probe() -> None:
        with httpx.Client(base_url=url, timeout=60) as c:
            while not done.is_set():
                t0 = time.perf_counter()
                c.get(f"/api/experiments/{eid}")
                slowest[0] = max(slowest[0], time.perf_counter() - t0)

    thread = threading.Thread(target=probe)
    thread.start()
    t0 = time.perf_counter()
    with httpx.Client(base_url=url, timeout=600) as c:
        received = fetch(c)
    seconds = time.perf_counter() - t0
    done.set()
    thread.join()
    return {
        "seconds": seconds,
        "mb": received / 1e6,
        "server_peak_mb": peak_mb(pid),
        "probe_max_ms": slowest[0] * 1e3,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--samples", type=int, default=100_000)
    p.add_argument("--dim", type=int, default=7)
    p.add_argument("--n", type=int, default=1000)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "big.sqlite3"
        eid = fill(db, args.samples, args.dim, args.n)
        served = Served(db, env={"EPHE_TOKEN": ""}).start()
        assert served.proc is not None
        pid, iterations = served.proc.pid, args.samples // args.n

        def paged(c: httpx.Client) -> int:
            total = 0
            for it in range(iterations):
                after = None
                while True:
                    page = {"iteration": it, "limit": 1000}
                    r = c.get(
                        f"/api/experiments/{eid}/samples",
                        params=page if after is None else {**page, "after": after},
                    )
                    total += len(r.content)
                    after = r.json()["next_after"]
                    if after is None:
                        break
            return total

        def export(fmt: str) -> Callable[[httpx.Client], int]:
            def fetch(c: httpx.Client) -> int:
                total = 0
                path = f"/api/experiments/{eid}/export"
                with c.stream("GET", path, params={"format": fmt}) as r:
                    for chunk in r.iter_bytes():
                        total += len(chunk)
                return total

            return fetch

        try:
            rows = [
                ("reference: /samples pages", timed(served.url, pid, eid, paged)),
                ("export csv (samples)", timed(served.url, pid, eid, export("csv"))),
                ("export jsonl (everything)", timed(served.url, pid, eid, export("jsonl"))),
            ]
        finally:
            served.stop()
    print(f"{args.samples} samples, {args.dim} parameters, N = {args.n}")
    print(f"{'':28} {'s':>7} {'MB':>7} {'server peak MB':>15} {'probe max ms':>13}")
    for name, r in rows:
        print(
            f"{name:28} {r['seconds']:7.2f} {r['mb']:7.1f} {r['server_peak_mb']:15.0f} "
            f"{r['probe_max_ms']:13.1f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
