"""Flags several subcommands share, with their environment variables."""

from __future__ import annotations

import argparse
import json
import logging

from agent.new_experiment import ExperimentRequest
from agent.sim_pool import SimPool
from ephe.cli.logs import LogSettings, add_logging
from ephe.cli.options import Parser
from ephe.client import ServerError, ServerUnreachable
from ephe.contract import DEFAULT_METHOD, TASK_IDS
from ephe.contract.exits import EXIT_FAILED, EXIT_REFUSED, EXIT_UNREACHABLE, EXIT_USAGE

DEFAULT_SERVER = "http://127.0.0.1:8000"
log = logging.getLogger("ephe.agent")


def add_server(p: Parser, retry_budget: float | None = None) -> None:
    """The learner's address and token; with ``retry_budget``, how long a call keeps trying."""
    p.option("--server", env="EPHE_SERVER", default=DEFAULT_SERVER, help="the learner's URL")
    p.option(
        "--token",
        env="EPHE_TOKEN",
        help="the server's EPHE_TOKEN, if it has one (the variable keeps it out of `ps`)",
    )
    if retry_budget is not None:
        p.option(
            "--retry-budget",
            env="EPHE_RETRY_BUDGET",
            type=float,
            default=retry_budget,
            metavar="S",
            help="seconds one call to the server keeps retrying before the command gives up "
            "with exit status 4",
        )
    p.add_argument("--quiet", action="store_true", help="no progress output (warnings only)")
    add_logging(p)


def add_workers(p: Parser) -> None:
    p.option("--workers", type=int, default=1, help="worker processes")
    p.option(
        "--batch", type=int, help="samples leased and simulated at once (default: N, all of them)"
    )
    p.option("--agent", help="agent name prefix (default: sim-<host>-<pid>)")


def add_experiment(p: Parser) -> None:
    p.option("--task", required=True, choices=TASK_IDS, help="the task (required)")
    p.option(
        "--method",
        default=DEFAULT_METHOD,
        help="the method (the server lists them at /api/methods)",
    )
    p.option("--name", help="experiment name (default: '<task> <method>')")
    p.option("--iterations", type=int, help="max iterations (default: the task's)")
    p.option("--n", type=int, help="samples per iteration N (default: the task's)")
    p.option("--seed", type=int, help="the experiment's seed (default: drawn by the server)")
    p.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="method option (JSON value), e.g. --option k=10",
    )
    p.add_argument("--new", action="store_true", help="always create a new experiment (no resume)")
    add_labels(
        p,
        tag="a tag of the experiment (repeat); on resume the tags given replace its own",
        note="the experiment's note; on resume it replaces its own",
    )


def add_labels(p: Parser, *, tag: str, note: str) -> None:
    """``--tag T`` (repeat; None when not given) and ``--note TEXT``: an experiment's labels
    (their rules: :mod:`ephe.contract.labels`, checked by the server)."""
    p.add_argument("--tag", action="append", metavar="T", help=tag)
    p.option("--note", metavar="TEXT", help=note)


def pool(args: argparse.Namespace) -> SimPool:
    return SimPool(
        server=args.server,
        token=args.token,
        workers=args.workers,
        batch=args.batch,
        agent=args.agent,
        quiet=args.quiet,
        retry_budget=args.retry_budget,
        log=LogSettings(args.log_level, args.log_format),
    )


def request(args: argparse.Namespace) -> ExperimentRequest:
    options: dict[str, object] = {}
    for item in args.option:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--option needs KEY=VALUE, got {item!r}")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value
    return ExperimentRequest(
        task=args.task,
        method=args.method,
        name=args.name,
        max_iterations=args.iterations,
        n_per_iteration=args.n,
        seed=args.seed,
        options=options,
        new=args.new,
        tags=args.tag,
        note=args.note,
    )


def exit_status(error: Exception) -> int:
    """The exit status for a call that failed (:mod:`ephe.contract.exits`)."""
    if isinstance(error, ServerUnreachable):
        return EXIT_UNREACHABLE
    if isinstance(error, ServerError):
        return EXIT_REFUSED if error.refused else EXIT_FAILED
    return EXIT_USAGE


def fail(text: str, status: int = EXIT_USAGE) -> int:
    """Log why the command stops; the status to exit with."""
    log.error(text)
    return status
