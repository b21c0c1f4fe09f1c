"""``python -m bench.compare.screen``: a quick screen of method variants on one task.

    python -m bench.compare.screen TASK RUNS ITERATIONS KEY=METHOD[:OPTIONS_JSON] ...

e.g. ``python -m bench.compare.screen balancer 20 5 cw=ephe-cw 'm=ephe-cw-mirrored:{"history":1}'``.
Runs every variant in one lockstep (run r of each has the same seed, as in bench.compare) and
prints, per iteration, the fraction of runs meeting the task's success criterion and the mean
over runs of the iteration's mean return. Nothing is cached or written: it is for choosing
options before a comparison, not for the record.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence

from agent.tasks import get_task
from bench.compare import stats
from bench.compare.plan import TASKS
from bench.reproduce.backends import InProcessBackend
from bench.reproduce.figures import Line
from bench.reproduce.lockstep import run_lockstep


def parse_line(spec: str) -> Line:
    key, _, rest = spec.partition("=")
    method, _, options = rest.partition(":")
    return Line(key, key, method, json.loads(options) if options else {})


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) < 4:
        print(__doc__, file=sys.stderr)
        return 2
    task = TASKS[args[0]]
    runs, iterations = int(args[1]), int(args[2])
    lines = [parse_line(spec) for spec in args[3:]]
    start = time.perf_counter()
    backend = InProcessBackend()
    try:
        run = run_lockstep(
            get_task(task.task_id), lines, runs=runs, iterations=iterations, backend=backend,
            base_seed=1, overrides=task.overrides,
        )  # fmt: skip
    finally:
        backend.close()
    per_theta = int(task.overrides.get("episodes_per_theta", 1))
    print(f"{task.key}: {runs} runs, {iterations} iterations, {time.perf_counter() - start:.0f} s")
    for line in lines:
        out = stats.outcomes(task, run.lines[line.key], per_theta)
        print(f"{line.key:12s} success {' '.join(f'{s:.2f}' for s in out.success.mean(axis=0))}")
        print(f"{'':12s} mean    {' '.join(f'{m:.0f}' for m in out.score.mean(axis=0))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
