"""``ephe-agent sim``: sim workers on an existing experiment (by id, or by name once it
exists)."""

from __future__ import annotations

import argparse
from typing import Any

from agent.commands.common import add_server, add_workers, exit_status, fail, log, pool
from agent.new_experiment import wait_for_unfinished
from agent.sim_pool import supervise
from agent.sim_worker import RETRY_BUDGET, TaskMismatch, task_for
from ephe.client import LearnerClient, RetryPolicy, ServerError, ServerUnreachable


def add(sub: Any) -> None:
    p = sub.add_parser("sim", help="run sim workers on an existing experiment")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--experiment", type=int, help="experiment id")
    which.add_argument(
        "--name", help="the unfinished experiment of this name (waits until it exists)"
    )
    add_server(p, retry_budget=RETRY_BUDGET)
    add_workers(p)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    workers = pool(args)
    log.info("asking %s for the experiment", args.server, extra={"server": args.server})
    retry = RetryPolicy(budget=args.retry_budget)
    with LearnerClient(args.server, token=args.token, retry=retry) as client:
        try:
            if args.experiment is not None:
                experiment = client.experiment(args.experiment)
            else:
                experiment = wait_for_unfinished(client, args.name, workers.say)
            task_for(experiment)
        except (ServerError, TaskMismatch, ServerUnreachable) as e:
            return fail(str(e), exit_status(e))
    return supervise(workers, experiment)
