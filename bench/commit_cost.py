"""How long a synced SQLite commit takes with an update's state in it, beside a small one.

    python -m bench.commit_cost [--state-kib 707] [--commits 15]

A lease of one experiment that queues behind the commit of another experiment's update waits
for that commit: the update writes the method's whole state (CMA-ES at dimension 256: 707 KiB
of JSON) into the WAL and syncs it to disk. This measures, on the store's own settings (WAL,
``synchronous=FULL``) in a fresh file in the temporary directory, the commit of one small row
alone (what a result costs) and of the same row with a state of ``--state-kib`` rewritten, in
one run, alternated, so each is beside the other on the same disk and load.
"""

from __future__ import annotations

import argparse
import sqlite3
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _commit(conn: sqlite3.Connection, state: str | None) -> float:
    t0 = time.perf_counter()
    conn.execute("BEGIN IMMEDIATE")
    if state is not None:
        conn.execute("UPDATE experiments SET state = ? WHERE id = 1", (state,))
    conn.execute("INSERT INTO results (ret) VALUES (?)", (1.0,))
    conn.execute("COMMIT")
    return time.perf_counter() - t0


def measure(state_kib: int, commits: int) -> dict[str, dict[str, float]]:
    with tempfile.TemporaryDirectory() as tmp:
        conn = sqlite3.connect(Path(tmp) / "commit.sqlite3", isolation_level=None)
        conn.execute("PRAGMA journal_mode = WAL")
        conn.execute("PRAGMA synchronous = FULL")
        conn.execute("CREATE TABLE experiments (id INTEGER PRIMARY KEY, state TEXT NOT NULL)")
        conn.execute("CREATE TABLE results (id INTEGER PRIMARY KEY, ret REAL NOT NULL)")
        conn.execute("INSERT INTO experiments VALUES (1, '')")
        times: dict[str, list[float]] = {"small": [], "with state": []}
        for i in range(commits):
            times["small"].append(_commit(conn, None))
            times["with state"].append(_commit(conn, str(i % 10) * (state_kib * 1024)))
        conn.close()
    return {
        kind: {
            "median_ms": float(np.median(t) * 1000),
            "p90_ms": float(np.percentile(t, 90) * 1000),
            "max_ms": float(np.max(t) * 1000),
        }
        for kind, t in times.items()
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--state-kib", type=int, default=707)
    ap.add_argument("--commits", type=int, default=15)
    args = ap.parse_args(argv)
    for kind, row in measure(args.state_kib, args.commits).items():
        print(
            f"synced commit {kind:10s}: median {row['median_ms']:.1f} ms  "
            f"p90 {row['p90_ms']:.1f} ms  max {row['max_ms']:.1f} ms",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
