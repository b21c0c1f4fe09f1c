"""The pure-sim worker: lease θ in batches, evaluate them in one vectorized call, post returns.

Each batch's episodes run in lockstep (``SimTask.evaluate_seeded``) with seeds derived from the
experiment (``agent.seeding``), so the return of a sample is the same whichever worker runs it.
With the experiment's ``episodes_per_theta`` E > 1 each θ runs E episodes
(:mod:`agent.multistart`) and its mean is posted, the E returns as the metric
``episode_returns``. The best episode of each batch is posted with its decimated trajectory for
the dashboard's replay. Computed returns are posted before the worker leases more, and posting
retries through a server restart (within the client's retry budget), so no computed return is
lost; a first
stop request (Ctrl-C) lets the current batch finish and be posted, a second one gives up at
once.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agent import multistart
from agent.tasks import TASK_IDS, get_task
from agent.tasks.base import SimTask
from ephe.cli.logs import LogSettings, configure
from ephe.client import LearnerClient, RetryPolicy, ServerError, ServerUnreachable
from ephe.contract import Experiment, LeasedSample, ResultItem

#: trajectories are decimated to about this many rows (enough for a smooth replay)
TRAJECTORY_ROWS = 500
#: seconds a lease request may wait on the server for the next iteration
LONG_POLL = 10.0
#: seconds a worker keeps retrying one call before it reports the server unreachable: long
#: enough to ride out a server restart
RETRY_BUDGET = 300.0


class TaskMismatch(Exception):
    """The experiment is not one this worker can simulate."""


def task_for(experiment: Experiment) -> SimTask:
    """The simulated task an experiment names, checked against its θ; else a clear refusal."""
    name = experiment["task"]
    if name not in TASK_IDS:
        raise TaskMismatch(
            f"experiment {experiment['id']} runs task {name!r}, which is not a simulated task; "
            f"the sim worker runs {', '.join(TASK_IDS)}"
        )
    task = get_task(name)
    got, want = len(experiment["param_names"]), len(task.param_names)
    if got != want:
        raise TaskMismatch(
            f"experiment {experiment['id']} has {got} parameters but task {name!r} takes θ of "
            f"length {want} ({', '.join(task.param_names[:8])}{', …' if want > 8 else ''})"
        )
    return task


@dataclass
class WorkerStats:
    episodes: int = 0
    posted: int = 0
    refused: int = 0
    batches: int = 0
    last_refusal: str | None = None
    returns: list[float] = field(default_factory=list)


def decimation(task: SimTask) -> int:
    return max(1, math.ceil(task.max_steps / TRAJECTORY_ROWS))


def episodes_per_theta(experiment: Experiment) -> int:
    """The experiment's multi-start setting (1 from a server that does not know it)."""
    return int(experiment.get("episodes_per_theta") or 1)


def evaluate_batch(
    task: SimTask, experiment: Experiment, samples: list[LeasedSample], decimate: int
) -> multistart.MultiRollout:
    """Run the leased samples' episodes, seeded from the experiment, every θ recorded."""
    return multistart.evaluate(
        task,
        np.array([s["theta"] for s in samples], dtype=np.float64),
        experiment_seed=experiment["seed"],
        iteration=int(samples[0]["iteration"]),
        indices=np.array([s["index"] for s in samples], dtype=np.int64),
        episodes_per_theta=episodes_per_theta(experiment),
        trajectories=range(len(samples)),
        decimate=decimate,
    )


def result_items(
    samples: list[LeasedSample], rollout: multistart.MultiRollout, agent: str
) -> list[ResultItem]:
    """One result per sample (with several episodes, their mean and their returns); the
    batch's best θ carries its first episode's trajectory."""
    best = int(np.argmax(rollout.returns))
    items: list[ResultItem] = []
    for k, s in enumerate(samples):
        metrics: dict[str, Any] = {"steps": int(rollout.steps[k])}
        if rollout.episode_returns.shape[1] > 1:
            metrics[multistart.METRIC] = [float(r) for r in rollout.episode_returns[k]]
        item: ResultItem = {
            "sample_id": s["id"],
            "return": float(rollout.returns[k]),
            "agent": agent,
            "metrics": metrics,
        }
        # Echo the server's identity of the sample: a server that hands them out refuses a
        # result meant for another store or experiment instead of filing it.
        if "store_id" in s:
            item["store_id"] = s["store_id"]
        if "experiment_id" in s:
            item["experiment_id"] = s["experiment_id"]
        if k == best:
            item["trajectory"] = rollout.trajectories[k].to_json()
        items.append(item)
    return items


def run_worker(
    client: LearnerClient,
    experiment_id: int,
    *,
    agent: str,
    batch: int | None = None,
    stop: threading.Event | None = None,
    on_batch: Callable[[WorkerStats], None] | None = None,
) -> WorkerStats:
    """Work on one experiment until it finishes or ``stop`` is set; return what was done."""
    stop = stop or threading.Event()
    experiment = client.experiment(experiment_id)
    task = task_for(experiment)
    count = batch or experiment["n_per_iteration"]
    decimate = decimation(task)
    stats = WorkerStats()
    while not stop.is_set():
        lease = client.lease(experiment_id, count, agent, wait=LONG_POLL)
        if lease["next"] == "stop":
            break
        samples = lease["samples"]
        if not samples:
            stop.wait(min(lease["retry_after"] or 1.0, 5.0))
            continue
        rollout = evaluate_batch(task, experiment, samples, decimate)
        # The whole batch in one request; each result is still judged on its own.
        for answer in client.post_results(result_items(samples, rollout, agent)):
            if answer["accepted"]:
                stats.posted += 1
            else:
                # Stale (the iteration moved on without us) or refused by the method: the
                # server keeps it on record; nothing more to do with this sample.
                stats.refused += 1
                stats.last_refusal = answer["detail"]
        stats.returns.extend(float(r) for r in rollout.returns)
        stats.episodes += len(samples) * episodes_per_theta(experiment)
        stats.batches += 1
        if on_batch is not None:
            on_batch(stats)
    return stats


def worker_main(
    server: str,
    experiment_id: int,
    agent: str,
    batch: int | None,
    token: str | None,
    stop: Any,
    hard_stop: Any,
    results: Any,
    retry_budget: float = RETRY_BUDGET,
    log: LogSettings | None = None,
) -> None:
    """Entry point of one worker process (started by ``ephe-agent sim``)."""
    import signal

    # The parent turns Ctrl-C into `stop` (finish and post the batch) and `hard_stop`.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    configure(log or LogSettings())  # a spawned process starts with no logging set up
    with LearnerClient(
        server, token=token, retry=RetryPolicy(budget=retry_budget), should_stop=hard_stop.is_set
    ) as client:
        try:
            stats = run_worker(client, experiment_id, agent=agent, batch=batch, stop=stop)
            results.put((agent, "done", stats.episodes, stats.posted, stats.refused))
        except TaskMismatch as e:
            results.put((agent, "mismatch", str(e), 0, 0))
        except ServerError as e:
            results.put((agent, "refused" if e.refused else "failed", str(e), 0, 0))
        except ServerUnreachable as e:
            results.put((agent, "unreachable", str(e), 0, 0))
