"""``ephe-agent label``, ``archive``, ``unarchive`` and ``delete``: an experiment's labels and
its life after the learning, one call of the learner's API each (docs/api.md, "Labels, the
list, archive and delete")."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from agent.commands.common import add_labels, add_server, exit_status, fail, log
from ephe.client import LearnerClient, RetryPolicy, ServerError, ServerUnreachable
from ephe.contract.exits import EXIT_OK

#: s a call keeps retrying: a person is waiting for the answer
LIFECYCLE_RETRY_BUDGET = 30.0

#: what a command does with the client; the line it logs when done
Call = Callable[[LearnerClient, argparse.Namespace], str]


def add_parsers(sub: Any) -> None:
    """The four subcommands."""
    p = _parser(sub, "label", "change an experiment's name, tags or note", _label)
    p.option("--name", help="the new name")
    add_labels(
        p,
        tag="a tag (repeat); the tags given replace the experiment's whole list",
        note="the new note ('' removes it)",
    )
    p.add_argument("--no-tags", action="store_true", help="remove every tag")
    _parser(sub, "archive", "hide an experiment and hand out no more of its leases", _archive)
    _parser(sub, "unarchive", "give an archived experiment back as it was", _unarchive)
    p = _parser(sub, "delete", "remove an experiment with all its samples and updates", _delete)
    p.add_argument(
        "--force",
        action="store_true",
        help="delete even while agents hold live leases (their results are then refused)",
    )


def _parser(sub: Any, name: str, help: str, call: Call) -> Any:
    p = sub.add_parser(name, help=help, description=help[0].upper() + help[1:] + ".")
    p.add_argument("experiment", type=int, metavar="ID", help="the experiment's id")
    add_server(p, retry_budget=LIFECYCLE_RETRY_BUDGET)
    p.set_defaults(func=lambda args: run(call, args))
    return p


def run(call: Call, args: argparse.Namespace) -> int:
    retry = RetryPolicy(budget=args.retry_budget)
    try:
        with LearnerClient(args.server, token=args.token, retry=retry) as client:
            done = call(client, args)
    except ValueError as e:
        return fail(str(e))
    except ServerError as e:
        return fail(f"experiment {args.experiment}: {e.detail}", exit_status(e))
    except ServerUnreachable as e:
        return fail(f"experiment {args.experiment}: {e}", exit_status(e))
    log.info(done)
    return EXIT_OK


def _label(client: LearnerClient, args: argparse.Namespace) -> str:
    if args.no_tags and args.tag:
        raise ValueError("--tag and --no-tags contradict each other")
    tags = [] if args.no_tags else args.tag
    if args.name is None and tags is None and args.note is None:
        raise ValueError("nothing to change: give --name, --tag, --no-tags or --note")
    e = client.label(args.experiment, name=args.name, tags=tags, note=args.note)
    tags, note = e.get("tags", []), e.get("note", "")
    return f"experiment {e['id']} {e['name']!r}: tags {tags}, note {note!r}"


def _archive(client: LearnerClient, args: argparse.Namespace) -> str:
    e = client.archive(args.experiment)
    return f"experiment {e['id']} {e['name']!r} archived (status {e['status']})"


def _unarchive(client: LearnerClient, args: argparse.Namespace) -> str:
    e = client.unarchive(args.experiment)
    return f"experiment {e['id']} {e['name']!r} unarchived (status {e['status']})"


def _delete(client: LearnerClient, args: argparse.Namespace) -> str:
    gone = client.delete_experiment(args.experiment, force=args.force)
    removed = ", ".join(f"{n} {table}" for table, n in gone["removed"].items())
    leases = gone["live_leases"]
    held = f"; live leases dropped: {leases}" if leases else ""
    return f"experiment {gone['experiment_id']} deleted: {removed}{held}"
