"""``ephe-agent create`` and ``ephe-agent run``: an experiment from a task's defaults (or the
unfinished one of that name); ``create`` prints its id, ``run`` runs sim workers on it."""

from __future__ import annotations

import argparse
from typing import Any

from agent.commands.common import (
    add_experiment,
    add_server,
    add_workers,
    exit_status,
    fail,
    log,
    pool,
    request,
)
from agent.new_experiment import NameTaken, create_or_resume
from agent.sim_pool import supervise
from agent.sim_worker import RETRY_BUDGET
from ephe.client import LearnerClient, RetryPolicy, ServerError, ServerUnreachable
from ephe.contract import Experiment
from ephe.contract.exits import EXIT_OK

#: s a call of ``ephe-agent create`` keeps retrying: a person is waiting for the answer
CREATE_RETRY_BUDGET = 30.0


def add_create(sub: Any) -> None:
    p = sub.add_parser(
        "create",
        help="create an experiment from a task's defaults unless an unfinished one of that "
        "name exists; print its id",
    )
    add_experiment(p)
    add_server(p, retry_budget=CREATE_RETRY_BUDGET)
    p.set_defaults(func=create)


def add_run(sub: Any) -> None:
    p = sub.add_parser(
        "run", help="create an experiment from a task's defaults (or resume it) and run it"
    )
    add_experiment(p)
    add_server(p, retry_budget=RETRY_BUDGET)
    add_workers(p)
    p.set_defaults(func=run)


def _experiment(args: argparse.Namespace) -> Experiment | int:
    """The experiment to work on, or the exit status after saying why there is none."""
    try:
        wanted = request(args)
    except ValueError as e:
        return fail(str(e))
    retry = RetryPolicy(budget=args.retry_budget)
    with LearnerClient(args.server, token=args.token, retry=retry) as client:
        try:
            return create_or_resume(client, wanted, log.info)
        except ServerError as e:
            return fail(f"the server refused the experiment: {e.detail}", exit_status(e))
        except (NameTaken, ServerUnreachable) as e:
            return fail(str(e), exit_status(e))


def create(args: argparse.Namespace) -> int:
    experiment = _experiment(args)
    if isinstance(experiment, int):
        return experiment
    print(experiment["id"])
    return EXIT_OK


def run(args: argparse.Namespace) -> int:
    experiment = _experiment(args)
    if isinstance(experiment, int):
        return experiment
    return supervise(pool(args), experiment)
