"""``ephe-agent list``: the learner's experiments, filtered, as a table or as JSON."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

from agent.commands.common import add_server, exit_status, fail
from ephe.client import LearnerClient, RetryPolicy, ServerError, ServerUnreachable
from ephe.contract import Experiment
from ephe.contract.exits import EXIT_OK
from ephe.contract.labels import ARCHIVED_FILTERS

#: s a call keeps retrying: a person is waiting for the answer
LIST_RETRY_BUDGET = 30.0
COLUMNS = ("id", "name", "task", "method", "status", "iteration", "tags")


def add_parser(sub: Any) -> None:
    p = sub.add_parser("list", help="list the experiments (not archived ones unless asked)")
    p.option("--status", choices=("running", "paused", "finished"), help="only this status")
    p.option("--task", help="only this task")
    p.option("--method", help="only this method")
    p.add_argument(
        "--tag", action="append", default=[], help="only those with this tag (repeatable)"
    )
    p.option("--search", metavar="TEXT", help="only those with TEXT in the name or the note")
    p.option(
        "--archived",
        choices=ARCHIVED_FILTERS,
        default="exclude",
        help="exclude archived experiments, show only them, or include them",
    )
    p.option("--limit", type=int, help="at most this many (default: all)")
    p.add_argument("--json", action="store_true", help="one JSON array, as the API answers")
    add_server(p, retry_budget=LIST_RETRY_BUDGET)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.limit is not None and args.limit < 1:
        return fail(f"--limit must be at least 1, got {args.limit}")
    filters = {
        "status": args.status,
        "task": args.task,
        "method": args.method,
        "tags": args.tag,
        "q": args.search,
        "archived": args.archived,
    }
    retry = RetryPolicy(budget=args.retry_budget)
    try:
        with LearnerClient(args.server, token=args.token, retry=retry) as client:
            if args.limit is None:
                found = list(client.iter_experiments(**filters))
                total = len(found)
            else:
                page = client.experiment_page(limit=args.limit, **filters)
                found, total = page.experiments, page.total
    except (ServerError, ServerUnreachable) as e:
        return fail(f"the experiments cannot be listed: {e}", exit_status(e))
    if args.json:
        json.dump(found, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(table(found))
        if total > len(found):
            sys.stdout.write(f"({len(found)} of {total}; --limit shows more)\n")
    return EXIT_OK


def table(experiments: Sequence[Experiment]) -> str:
    """A plain-text table, one experiment a line; archived ones marked in the status."""
    rows = [list(COLUMNS)] + [_cells(e) for e in experiments]
    widths = [max(len(r[i]) for r in rows) for i in range(len(COLUMNS))]
    return "".join(
        "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() + "\n" for r in rows
    )


def _cells(e: Experiment) -> list[str]:
    status = e["status"] + (" (archived)" if e.get("archived_at") is not None else "")
    return [
        str(e["id"]),
        e["name"],
        e["task"],
        e["method"],
        status,
        str(e["iteration"]),
        ",".join(e.get("tags", [])),
    ]
