"""The controller a lab keeps, tested on equal terms: each run's final η from every start.

The hardware protocols' success ("a θ found within five iterations") credits a θ for one good
episode, from whichever start the schedule gave it: in the approach task a θ drawn while the
schedule is at X1 (ball 2 dm ahead) is judged on the easiest start. Multi-start evaluation
(``episodes_per_theta``) buys a fairer comparison of θ with episodes, so what it buys shows in
the controller learned, not in that criterion. This test runs every run's final η (the mean of
its search distribution, what a lab would keep) once from each start of the task's schedule
(X1–X4 for the approach task; four episodes with their own random starts otherwise), with the
same seeds for every run and method, outside the run's episode budget.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from agent import multistart
from agent.tasks import get_task
from bench.compare.plan import TASKS, CompareTask
from bench.compare.run import Done, cache_path
from bench.reproduce.lockstep import LineRuns

#: episodes per final η: the approach task's four starts
TEST_EPISODES = 4
#: the test episodes' experiment seed (the same for every run and method: paired)
TEST_SEED = 20_170_000


def final_test(task: CompareTask, runs: LineRuns) -> dict[str, Any]:
    """Each run's final η over ``TEST_EPISODES`` starts: per-start mean returns, the runs
    whose η succeeds from every start and those whose mean over the starts succeeds."""
    sim = get_task(task.task_id)
    indices = np.zeros(runs.runs, dtype=np.int64)  # one plan, the same for every run
    seeds, episodes = multistart.episode_plan(sim, TEST_SEED, 0, indices, TEST_EPISODES)
    out = multistart.evaluate_planned(sim, runs.final_eta, seeds, episodes)
    per_episode = out.episode_returns  # (R, E): episode j from schedule entry j
    succeeded = per_episode >= task.success_return
    return {
        "episodes_per_run": TEST_EPISODES,
        "mean_return": round(float(per_episode.mean()), 1),
        "mean_return_per_start": [round(float(v), 1) for v in per_episode.mean(axis=0)],
        "runs_every_start": int(np.count_nonzero(succeeded.all(axis=1))),
        "runs_mean_succeeds": int(np.count_nonzero(out.returns >= task.success_return)),
        "starts_succeeded_per_run": [int(v) for v in succeeded.sum(axis=1)],
        "mean_return_per_run": [round(float(v), 1) for v in out.returns],
    }


def cached_final_test(done: Done, cache: Path | None) -> dict[str, Any]:
    """:func:`final_test` of a finished job, kept beside the job in ``cache`` (its episodes
    are the task's longest: a report from the cache should not rerun them)."""
    task = TASKS[done.job.task_key]
    (runs,) = done.run.lines.values()
    if cache is None:
        return final_test(task, runs)
    path = cache_path(cache, done.job).with_suffix(".final-test.json")
    if path.exists():
        kept: dict[str, Any] = json.loads(path.read_text())
        return kept
    result = final_test(task, runs)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(result))
    tmp.replace(path)
    return result
