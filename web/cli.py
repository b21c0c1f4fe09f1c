"""``ephe-dashboard``: watch a learner server in the browser.

ephe-dashboard --server URL [--port 8080] [--host 127.0.0.1] [--token T]
               [--operator-token OT] [--allow-host NAME ...]
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from ephe.cli.extras import needs_extra
from ephe.cli.logs import add_logging, configure_from
from ephe.cli.options import Parser, usage_error
from ephe.contract.exits import EXIT_OK
from ephe.contract.version import version_line
from web.access import startup_refusal

DEFAULT_SERVER = "http://127.0.0.1:8000"
log = logging.getLogger("ephe.dashboard")


def build_parser() -> Parser:
    p = Parser(
        prog="ephe-dashboard",
        description="Live learning curves, parameters and replays of an ephe-lab server.",
    )
    p.add_argument("--version", action="version", version=version_line("ephe-dashboard"))
    p.option("--server", env="EPHE_SERVER", default=DEFAULT_SERVER, help="the learner server's URL")
    p.option("--port", type=int, default=8080, help="the page's port")
    p.option(
        "--host",
        default="127.0.0.1",
        help="interface to serve the page on (127.0.0.1: this machine only)",
    )
    p.option(
        "--token",
        env="EPHE_TOKEN",
        help="the server's EPHE_TOKEN, if it has one; it never reaches a browser",
    )
    p.option(
        "--operator-token",
        env="EPHE_DASHBOARD_TOKEN",
        help="the token a person enters in the page to create, pause, resume and stop; "
        "without it the page is read-only, unless it is served on loopback for a server "
        "without a token; needed beyond loopback",
    )
    p.add_argument(
        "--allow-host",
        action="append",
        default=[],
        metavar="NAME",
        help="a host name the page is reached under besides IP addresses and localhost "
        "(requests naming any other Host are refused: DNS rebinding)",
    )
    p.add_argument(
        "--trace",
        type=Path,
        default=None,
        metavar="FILE",
        help="on exit, write when each finished iteration reached the dashboard and when it "
        "was pushed to each browser (JSON; python -m bench.dashboard_lag reads it)",
    )
    add_logging(p)
    return p


def serve(args: argparse.Namespace) -> int:
    from web.app import Dashboard

    configure_from(args)
    if not args.server.startswith(("http://", "https://")):
        return usage_error(
            "ephe-dashboard", f"--server needs http:// or https://, got {args.server!r}"
        )
    refusal = startup_refusal(args.host, args.operator_token)
    if refusal is not None:
        return usage_error("ephe-dashboard", refusal)
    dashboard = Dashboard(
        args.server,
        token=args.token,
        operator_token=args.operator_token,
        allowed_hosts=tuple(args.allow_host),
        host=args.host,
        port=args.port,
        trace=args.trace,
    )
    if dashboard.port != args.port:
        log.warning("port %d is taken; using %d", args.port, dashboard.port)
    done = threading.Event()

    def on_signal(signum: int, frame: Any) -> None:
        done.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    dashboard.start()
    shown = "127.0.0.1" if args.host in ("0.0.0.0", "::") else args.host
    page = f"http://{shown}:{dashboard.port}"
    log.info(
        "watching %s%s; open %s",
        args.server,
        " (with token)" if args.token else "",
        page,
        extra={"server": args.server, "page": page},
    )
    done.wait()
    dashboard.stop()
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return needs_extra("ephe-dashboard", "web", lambda: serve(args))


if __name__ == "__main__":
    sys.exit(main())
