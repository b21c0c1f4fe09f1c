"""``python -m bench.compare``: every method on every task, counted in episodes.

    python -m bench.compare [--tasks pendulum cartpole ...] [--methods ephe-ab-mean ...]
                            [--runs 20] [--budget EPISODES] [--server URL] [--jobs 2]
                            [--quick] [--out docs/results/compare]

Every (task, method) runs ``--runs`` experiments through the real ``Learner`` (in-process on a
temporary store, or the server at ``--server``) in :mod:`bench.reproduce`'s lockstep with its
seeding, for the task's episode budget (``--budget`` overrides it for every task). Writes
``compare.json``, ``<task>.csv``, ``<task>.png`` and ``README.md`` to ``--out``. ``--quick``
runs 3 runs of a short budget, for tests.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from bench.compare import goals, multistart_effect
from bench.compare.final_test import cached_final_test
from bench.compare.plan import ALL_LINES, METHOD_LINES, OURS, TASKS
from bench.compare.report import write_all
from bench.compare.run import Done, Job, cache_path, run_jobs
from bench.compare.summary import line_summary, worse_than

#: the hardware protocols (the most expensive episodes) first, then the benchmarks by the
#: goals' order
COST_ORDER = ("approach", "approach-x4", "balancer-hw", "cartpole", "balancer", "pendulum")


def parse(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", choices=list(TASKS), default=list(TASKS))
    p.add_argument("--methods", nargs="+", choices=list(ALL_LINES), default=None)
    p.add_argument("--runs", type=int, default=20)
    p.add_argument("--budget", type=int, default=None, help="episodes per run (all tasks)")
    p.add_argument("--server", default=None, help="a learner server's URL (else in-process)")
    p.add_argument("--token", default=os.environ.get("EPHE_TOKEN"))
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--quick", action="store_true", help="3 runs, short budgets")
    p.add_argument("--out", type=Path, default=Path("docs/results/compare"))
    p.add_argument(
        "--cache",
        type=Path,
        default=None,
        help="keep each finished (task, method) here and reuse it when run again",
    )
    p.add_argument(
        "--cached-only",
        action="store_true",
        help="run nothing: report the jobs --cache holds, list the others as not run",
    )
    return p.parse_args(argv)


def jobs_for(args: argparse.Namespace) -> list[Job]:
    runs = 3 if args.quick else args.runs
    jobs = []
    for key in sorted(args.tasks, key=COST_ORDER.index):
        task = TASKS[key]
        methods = args.methods or task.default_methods or [line.key for line in METHOD_LINES]
        budget = args.budget or (task.quick_budget if args.quick else task.budget)
        jobs += [Job(key, m, runs, budget, args.seed, args.server, args.token) for m in methods]
    return jobs


def assemble(
    args: argparse.Namespace, argv: Sequence[str], dones: Sequence[Done]
) -> dict[str, Any]:
    tasks: dict[str, Any] = {}
    for key in args.tasks:
        mine = [d for d in dones if d.job.task_key == key]
        if not mine:
            continue
        rows = [
            line_summary(d, cached_final_test(d, args.cache) if TASKS[key].hardware else None)
            for d in mine
        ]
        tasks[key] = {
            "success": TASKS[key].meaning,
            "rule": TASKS[key].rule,
            "success_return": TASKS[key].success_return,
            "methods": rows,
            "ours_significantly_worse": worse_than(OURS, mine, {r["key"]: r for r in rows}),
        }
    load = os.getloadavg()
    return {
        "meta": {
            "command": "python -m bench.compare " + shlex.join(argv),
            "ours": OURS,
            "runs": 3 if args.quick else args.runs,
            "seed": args.seed,
            "backend": args.server or "in-process Learner",
            "cpus": os.cpu_count(),
            "load_average_end": [round(v, 2) for v in load],
        },
        "tasks": tasks,
    }


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse(argv)
    jobs = jobs_for(args)
    start = time.perf_counter()

    def report(done: Done) -> None:
        print(
            f"  {done.job.task_key} {done.job.line_key}: {done.run.episodes} episodes in "
            f"{done.seconds:.0f} s ({time.perf_counter() - start:.0f} s so far)",
            flush=True,
        )

    missing: list[Job] = []
    if args.cached_only:
        if args.cache is None:
            raise SystemExit("--cached-only needs --cache")
        missing = [j for j in jobs if not cache_path(args.cache, j).exists()]
        jobs = [j for j in jobs if j not in missing]
    dones = run_jobs(jobs, args.jobs, report, args.cache)
    result = assemble(args, argv, dones)
    result["meta"]["not_run"] = [f"{j.task_key} {j.line_key}" for j in missing]
    result["goals"] = goals.check(result, OURS)
    result["multistart_effect"] = multistart_effect.effect(result["tasks"])
    result["meta"]["wall_seconds"] = round(time.perf_counter() - start, 1)
    write_all(args.out, result, dones)
    print(f"wrote {args.out} in {result['meta']['wall_seconds']:.0f} s")
    return 0
