"""One (task, method) lockstep run per job, through :func:`bench.reproduce.lockstep.run_lockstep`.

Each method runs in its own lockstep (all its runs together), so its wall time is its own; the
jobs share ``--jobs`` worker processes. Run r of every method has the same experiment seed
(``run_seed``), as in the reproduction: the comparison is paired by run.
"""

from __future__ import annotations

import multiprocessing as mp
import pickle
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from agent.tasks import get_task
from bench.compare.cache_key import cell_digest
from bench.compare.plan import ALL_LINES, TASKS, CompareTask
from bench.reproduce.backends import Backend, HttpBackend, InProcessBackend
from bench.reproduce.lockstep import TaskRun, run_lockstep


@dataclass(frozen=True)
class Job:
    task_key: str
    line_key: str
    runs: int
    budget: int
    seed: int
    server: str | None = None
    token: str | None = None


@dataclass(frozen=True)
class Done:
    job: Job
    run: TaskRun
    seconds: float  # wall time of this method's lockstep
    episodes_per_sample: int


def iterations_for(task: CompareTask, budget: int) -> int:
    """Updates that fit in ``budget`` episodes under the task's protocol (at least 1)."""
    n = int(task.overrides.get("n_per_iteration", get_task(task.task_id).defaults.n_per_iteration))
    per_theta = int(task.overrides.get("episodes_per_theta", 1))
    return max(1, budget // (n * per_theta))


def run_job(job: Job) -> Done:
    task = TASKS[job.task_key]
    backend: Backend = (
        InProcessBackend() if job.server is None else HttpBackend(job.server, job.token)
    )
    start = time.perf_counter()
    try:
        run = run_lockstep(
            get_task(task.task_id),
            [ALL_LINES[job.line_key]],
            runs=job.runs,
            iterations=iterations_for(task, job.budget),
            backend=backend,
            base_seed=job.seed,
            overrides=task.overrides,
        )
    finally:
        backend.close()
    per_theta = int(task.overrides.get("episodes_per_theta", 1))
    return Done(job, run, time.perf_counter() - start, per_theta)


def cache_path(cache: Path, job: Job) -> Path:
    """Where a finished job is kept: named by everything that decides its runs
    (:mod:`bench.compare.cache_key`: the body, the resolved options, the modules' source)."""
    task = TASKS[job.task_key]
    digest = cell_digest(task.task_id, ALL_LINES[job.line_key], task.overrides)
    name = f"{job.task_key}_{job.line_key}_r{job.runs}_b{job.budget}_s{job.seed}_{digest[:10]}"
    return cache / f"{name}.pickle"


def cached_job(job: Job, cache: Path | None) -> Done:
    """:func:`run_job`, or its result from ``cache`` when a run of the same job is kept there
    (so that a comparison interrupted, or extended by a method, reruns only what is new)."""
    if cache is None:
        return run_job(job)
    path = cache_path(cache, job)
    if path.exists():
        with path.open("rb") as f:
            kept: Done = pickle.load(f)
        return kept
    done = run_job(job)
    cache.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    with tmp.open("wb") as f:
        pickle.dump(done, f)
    tmp.replace(path)
    return done


def run_jobs(
    jobs: Sequence[Job],
    workers: int,
    report: Callable[[Done], None] | None = None,
    cache: Path | None = None,
) -> list[Done]:
    """Every job, in ``workers`` spawned processes (in this one with ``workers <= 1``)."""
    done: list[Done] = []
    if workers <= 1:
        for job in jobs:
            done.append(cached_job(job, cache))
            if report is not None:
                report(done[-1])
        return done
    context = mp.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        for result in pool.map(cached_job, jobs, [cache] * len(jobs)):
            done.append(result)
            if report is not None:
                report(result)
    return done
