"""The writer's share of one update: what a lease queued behind it waits for.

    python -m bench.update_write [--dim 256] [--updates 10] [--server-root DIR]

A result that completes its iteration is posted in two passes on the writer thread
(server/posting.py): the first reads the update's inputs and hands them to the update's
process, the second writes the results with the update, the next samples and the new state,
and commits. This runs both passes as the writer does (one group, each request in a
savepoint, the store's own settings on a fresh SQLite file) for a CMA-ES experiment at
``--dim`` with N = 8, computing each update in between, and prints the median time of each
pass and of the second pass's commit. ``--server-root`` imports the service from another
source tree, to compare commits in one run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def measure(body: dict[str, Any], updates: int) -> dict[str, float]:
    """In this process: the medians in ms (the service imported from ``sys.path``)."""
    import numpy as np

    from server.iteration import UpdateNeeded, prepare_update
    from server.learner import ExperimentSpec, Learner, ResultIn
    from server.store import Store
    from server.strategies import get_strategy

    with tempfile.TemporaryDirectory() as tmp:
        store = Store.open(Path(tmp) / "write.sqlite3")
        learner = Learner(store)
        eid = learner.create_experiment(ExperimentSpec.from_fields(body)).row.id
        times: dict[str, list[float]] = {"first": [], "second": [], "commit": []}
        for k in range(updates + 2):  # the first two warm the caches
            lease = learner.lease(eid, 8, "bench")
            items = [(s.id, ResultIn(ret=-float(i))) for i, s in enumerate(lease.samples)]
            t0 = time.perf_counter()
            with store.group(sync=True), store.savepoint():
                try:
                    learner.post_results(items, prepared={}, defer=True)
                except UpdateNeeded as e:
                    needed = e
            t1 = time.perf_counter()
            ready = prepare_update(get_strategy("cma-es"), needed.inputs, time.time())
            t2 = time.perf_counter()
            with store.group(sync=True):
                with store.savepoint():
                    learner.post_results(items, prepared={needed.sample_id: ready}, defer=True)
                t3 = time.perf_counter()
            t4 = time.perf_counter()
            if k >= 2:
                times["first"].append(t1 - t0)
                times["second"].append(t4 - t2)
                times["commit"].append(t4 - t3)
        store.close()
    return {f"{k}_ms": float(np.median(v) * 1e3) for k, v in times.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--dim", type=int, default=256)
    ap.add_argument("--updates", type=int, default=10)
    ap.add_argument("--server-root", type=Path, default=None)
    ap.add_argument("--json", action="store_true", help="print the medians as JSON only")
    ap.add_argument("--body", help="the experiment's body as JSON (default: the bench's own)")
    args = ap.parse_args(argv)
    if args.body is not None:
        body = json.loads(args.body)
    else:  # imported here: with --server-root this file runs beside another tree's bench/
        from bench.update_stall import experiment_body

        body = experiment_body("cma-es", args.dim, 8)
    if args.server_root is not None:  # the same measurement with the other tree's service
        cmd = [sys.executable, __file__, "--updates", str(args.updates), "--body", json.dumps(body)]
        env = {**os.environ, "PYTHONPATH": str(args.server_root)}
        out = subprocess.run(
            [*cmd, "--json"], cwd=args.server_root, env=env, check=True, capture_output=True,
            text=True,
        ).stdout  # fmt: skip
        row = json.loads(out)
    else:
        row = measure(body, args.updates)
    if args.json:
        print(json.dumps(row))
        return 0
    where = args.server_root or ROOT
    print(
        f"{where}: CMA-ES at dim {args.dim}, N = 8, median of {args.updates}: first pass "
        f"{row['first_ms']:.1f} ms, second pass {row['second_ms']:.1f} ms "
        f"(its commit {row['commit_ms']:.1f} ms)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
