"""``ephe-agent export ID``: an experiment's samples or updates as CSV or JSON Lines, to
standard output or a file."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from agent.commands.common import add_server, exit_status, fail
from ephe.client import LearnerClient, RetryPolicy, ServerError, ServerUnreachable
from ephe.contract.exits import EXIT_FAILED, EXIT_OK
from ephe.contract.export import EXPORT_FORMATS, EXPORT_TABLES

#: s a call keeps retrying before the download starts
EXPORT_RETRY_BUDGET = 30.0


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "export", help="write an experiment's samples or updates as CSV or JSON Lines"
    )
    p.add_argument("experiment", type=int, metavar="ID", help="the experiment's id")
    p.option("--format", choices=EXPORT_FORMATS, default="csv", help="the file format")
    p.option(
        "--table",
        choices=EXPORT_TABLES,
        help="csv: samples (the default) or updates; jsonl: only this table (default: the "
        "experiment, then every sample, then every update)",
    )
    p.option("--out", type=Path, metavar="FILE", help="write to FILE (default: standard output)")
    add_server(p, retry_budget=EXPORT_RETRY_BUDGET)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    retry = RetryPolicy(budget=args.retry_budget)
    fmt, table = args.format, args.table
    try:
        with LearnerClient(args.server, token=args.token, retry=retry) as client:
            client.experiment(args.experiment)  # a 404 before any file is made
            if args.out is None:
                client.export(args.experiment, sys.stdout.buffer, format=fmt, table=table)
                sys.stdout.buffer.flush()
                return EXIT_OK
            # into a file beside the target, renamed when whole: a broken download leaves
            # no half file under the name asked for
            part = args.out.with_name(args.out.name + ".part")
            try:
                with part.open("wb") as out:
                    client.export(args.experiment, out, format=fmt, table=table)
                os.replace(part, args.out)
            finally:
                part.unlink(missing_ok=True)
    except (ServerError, ServerUnreachable) as e:
        return fail(f"experiment {args.experiment} cannot be exported: {e}", exit_status(e))
    except OSError as e:
        return fail(f"cannot write {args.out}: {e}", EXIT_FAILED)
    return EXIT_OK
