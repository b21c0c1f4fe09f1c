"""An experiment from a task's defaults, or the unfinished one of the same name, resumed.

``ephe-agent run`` and ``ephe-agent create`` name a task and a method; the body is the paper's
settings for them (:mod:`ephe.contract.tasks`) with the request's changes. Asking again with
the same name picks up the unfinished experiment instead of starting another.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ephe.client import LearnerClient
from ephe.contract import Experiment, ExperimentBody, task_defaults


class NameTaken(Exception):
    """An unfinished experiment of that name runs another task or method."""


@dataclass(frozen=True)
class ExperimentRequest:
    task: str
    method: str
    name: str | None = None  # default "<task> <method>"
    max_iterations: int | None = None  # default the task's
    n_per_iteration: int | None = None  # default the task's N
    seed: int | None = None  # default drawn by the server
    options: Mapping[str, Any] = field(default_factory=dict)  # over the task's for the method
    new: bool = False  # always create, never resume
    tags: Sequence[str] | None = None  # the labels; None: none (on resume: keep its own)
    note: str | None = None

    def labels(self) -> dict[str, Any]:
        """The labels the request sets (for :meth:`LearnerClient.label` on resume)."""
        return {k: v for k, v in {"tags": self.tags, "note": self.note}.items() if v is not None}

    def body(self) -> ExperimentBody:
        body = task_defaults(self.task).experiment_body(
            self.method,
            name=self.name,
            max_iterations=self.max_iterations,
            n_per_iteration=self.n_per_iteration,
            seed=self.seed,
            tags=self.tags,
            note=self.note,
        )
        body["options"].update(self.options)
        return body


def create_or_resume(
    client: LearnerClient, request: ExperimentRequest, say: Callable[[str], None]
) -> Experiment:
    """The unfinished experiment of the request's name, or a new one; says which."""
    body = request.body()
    if not request.new:
        found = client.unfinished(body["name"])
        if found is not None:
            if found["task"] != request.task or found["method"] != request.method:
                raise NameTaken(
                    f"experiment {found['id']} named {found['name']!r} runs "
                    f"{found['method']} on {found['task']}, not {request.method} on "
                    f"{request.task}; choose another --name"
                )
            say(
                f"resuming experiment {found['id']} {found['name']!r} at iteration "
                f"{found['iteration']}"
            )
            if request.labels():
                # the labels asked for are the ones it has from now on, new or resumed
                found = client.label(found["id"], **request.labels())
            return found
    e = client.create_experiment(body)
    say(f"created experiment {e['id']} {e['name']!r} ({e['method']} on {e['task']})")
    return e


def wait_for_unfinished(
    client: LearnerClient,
    name: str,
    say: Callable[[str], None],
    *,
    every: float = 1.0,
    sleep: Callable[[float], None] = time.sleep,
) -> Experiment:
    """The unfinished experiment named ``name``; waits for another process to create it."""
    announced = False
    while True:
        found = client.unfinished(name)
        if found is not None:
            return found
        if not announced:
            say(f"waiting for an experiment named {name!r}")
            announced = True
        sleep(every)
