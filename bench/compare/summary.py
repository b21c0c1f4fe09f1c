"""Per (task, method): the numbers the comparison reports, as JSON-ready data."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from bench.compare import stats
from bench.compare.plan import BUDGETS, TASKS, label_of
from bench.compare.run import Done
from bench.reproduce.significance import compare


def _round(value: float | None, digits: int = 4) -> float | None:
    return None if value is None or not math.isfinite(value) else round(float(value), digits)


def budgets_of(out: stats.Outcomes) -> list[int]:
    """The standard budgets the run reached, and always the run's own last budget."""
    last = int(out.episodes[-1])
    return sorted(
        {b for b in BUDGETS if stats.at_budget(out, b) is not None and b <= last} | {last}
    )


def line_summary(done: Done, final_test: dict[str, Any] | None = None) -> dict[str, Any]:
    """The row of one (task, method); ``final_test``: its runs' final η tested from every
    start (:mod:`bench.compare.final_test`), reported with the hardware protocols."""
    task = TASKS[done.job.task_key]
    (runs,) = done.run.lines.values()
    out = stats.outcomes(task, runs, done.episodes_per_sample)
    lo, hi = stats.median_ci(out.first, out.censored)
    sigma = stats.sigma_ratio(runs)
    row: dict[str, Any] = {
        "key": runs.line.key,
        "label": label_of(runs.line.key),
        "method": runs.line.method,
        "options": dict(runs.line.options),
        "runs": runs.runs,
        "iterations": runs.iterations,
        "episodes_per_iteration": int(out.episodes[0]),
        "success": {str(b): stats.success_fraction(out, b) for b in budgets_of(out)},
        "mean_return": {
            str(b): _round(float(out.score[:, stats.at_budget(out, b) or 0].mean()), 2)
            for b in budgets_of(out)
        },
        "median_episodes_to_success": stats.km_median(out.first, out.censored),
        "median_ci95": [lo, hi],
        "never_succeeded": int(out.censored.sum()),
        "first_success_episodes": [
            None if c else int(f) for f, c in zip(out.first, out.censored, strict=True)
        ],
        "final_return_mean": _round(float(out.score[:, -1].mean()), 2),
        "final_return_median": _round(float(np.median(out.score[:, -1])), 2),
        "sigma_ratio_per_run": [_round(float(s), 6) for s in sigma],
        "sigma_ratio_median": _round(float(np.median(sigma)), 6),
        "collapsed_runs": int(np.count_nonzero(sigma < 1e-6)),
        "wall_seconds": round(done.seconds, 2),
        # on a shared machine wall time follows the neighbours' load; CPU time much less
        "cpu_seconds": round(done.run.cpu_evaluate + done.run.cpu_learner, 2),
        "episodes": done.run.episodes,
    }
    if task.hardware:
        row["hardware"] = hardware_protocol(stats.hardware_success(out))
        if final_test is not None:
            row["final_test"] = final_test
    return row


def hardware_protocol(success: np.ndarray[Any, np.dtype[np.bool_]]) -> dict[str, Any]:
    """The paper's five-run protocol: the first five runs' count, and over all runs the rate
    and the chance that five runs give at least 4 successes (binomial at the measured rate)."""
    p = float(success.mean())
    at_least_4 = 5 * p**4 * (1 - p) + p**5
    return {
        "successful_runs": int(success.sum()),
        "runs": int(success.size),
        "first_five": int(success[:5].sum()),
        "p_at_least_4_of_5": round(at_least_4, 4),
    }


def worse_than(
    ours: str, dones: Sequence[Done], summaries: Mapping[str, dict[str, Any]]
) -> list[dict[str, Any]]:
    """Every (budget, other method) where ours is significantly worse (two-sided Mann–Whitney
    over runs, α = 0.05, ours the lower): on the iteration mean return at the budget, and on
    episodes to first success (censored runs ranked last)."""
    by_key = {next(iter(d.run.lines)): d for d in dones}
    if ours not in by_key:
        return []
    task = TASKS[by_key[ours].job.task_key]

    def outs(d: Done) -> stats.Outcomes:
        return stats.outcomes(task, next(iter(d.run.lines.values())), d.episodes_per_sample)

    mine = outs(by_key[ours])
    found: list[dict[str, Any]] = []
    for key, done in by_key.items():
        if key == ours:
            continue
        other = outs(done)
        for b in budgets_of(mine):
            i, j = stats.at_budget(mine, b), stats.at_budget(other, b)
            if i is None or j is None:
                continue
            c = compare(ours, mine.score[:, i], key, other.score[:, j])
            if c.outcome == "less":
                found.append({"budget": b, "on": "mean return", **c.to_json()})
        c = compare(ours, -mine.first.astype(float), key, -other.first.astype(float))
        if c.outcome == "less":
            found.append({"budget": None, "on": "episodes to first success", **c.to_json()})
    return found
