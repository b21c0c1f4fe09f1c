"""``ephe-server``: run the learner service."""

from __future__ import annotations

import argparse
import gc
import os
import sys
from pathlib import Path

from ephe.cli.extras import needs_extra
from ephe.cli.logs import add_logging, configure_from
from ephe.cli.options import Parser, usage_error
from ephe.contract.exits import EXIT_FAILED, EXIT_OK
from ephe.contract.version import version_line
from server.settings import ExposureError, Settings, db_location


def add_db(p: Parser) -> None:
    """``--db`` and ``EPHE_DB``, the same for serving, ``check`` and ``backup``: a command
    run beside the server finds its store as the server does."""
    p.option(
        "--db",
        env="EPHE_DB",
        default=str(Settings().db_path),
        help="SQLite file, or a PostgreSQL URL postgresql://… that several server replicas "
        "may share (docs/scaling.md; check and backup work on a file)",
    )


def build_parser() -> Parser:
    d = Settings()
    p = Parser(
        prog="ephe-server",
        description="The ephe-lab learner service: experiments, θ samples over HTTP, updates. "
        "Also: 'ephe-server check [--db FILE]' and 'ephe-server backup [--db FILE] --out FILE'.",
    )
    p.add_argument("--version", action="version", version=version_line("ephe-server"))
    p.option("--host", env="EPHE_HOST", default=d.host, help="interface to bind")
    p.option("--port", env="EPHE_PORT", default=d.port, type=int, help="port")
    add_db(p)
    p.env_only(
        "EPHE_TOKEN",
        dest="token",
        help="the bearer token every /api call must carry (needed beyond loopback)",
    )
    p.option(
        "--lease-seconds",
        default=d.default_lease_seconds,
        type=float,
        help="lease time of experiments that set none",
    )
    p.option(
        "--synchronous",
        choices=("FULL", "NORMAL"),
        default=d.synchronous,
        help="SQLite durability: FULL survives power loss, NORMAL a process crash",
    )
    p.option(
        "--allowed-host",
        env="EPHE_ALLOWED_HOSTS",
        append=True,
        metavar="NAME",
        help="a Host name clients reach the server by, besides loopback and --host (repeat; "
        "'*' for any, behind a proxy that checks Host; the variable comma-separated)",
    )
    p.option(
        "--allowed-origin",
        env="EPHE_ALLOWED_ORIGINS",
        append=True,
        metavar="ORIGIN",
        help="a web page origin (scheme://host[:port]) allowed to send writes (repeat; the "
        "variable comma-separated)",
    )
    p.option(
        "--header-timeout",
        type=float,
        default=d.header_timeout_s,
        help="seconds a request's headers may take to arrive",
    )
    add_logging(p)
    return p


def _refused_url(command: str, db: str) -> bool:
    """True (and said why) when ``--db`` (or ``EPHE_DB``) names a PostgreSQL database: these
    work on a file."""
    from server.store.postgres import BACKUP_ADVICE, is_url

    if not is_url(db):
        return False
    print(f"ephe-server {command}: {BACKUP_ADVICE}", file=sys.stderr)
    return True


def check_command(argv: list[str]) -> int:
    """``ephe-server check [--db FILE]``: the full integrity check, as at start but thorough."""
    from server.store.integrity import StoreDamaged, check

    p = Parser(
        prog="ephe-server check", description="Check a store's integrity (safe while it runs)."
    )
    add_db(p)
    args = p.parse_args(argv)
    if _refused_url("check", args.db):
        return EXIT_FAILED
    db = Path(args.db)
    if not db.exists():
        return usage_error("ephe-server check", f"{db}: no such file")
    try:
        check(db, "full")
    except StoreDamaged as e:
        print(f"ephe-server check: {e}", file=sys.stderr)
        return EXIT_FAILED
    print(f"{db}: ok")
    return EXIT_OK


def backup_command(argv: list[str]) -> int:
    """``ephe-server backup [--db FILE] --out FILE``: an online backup (SQLite backup API)."""
    from server.store.backup import backup
    from server.store.integrity import StoreDamaged

    p = Parser(
        prog="ephe-server backup",
        description="Copy a store to a backup file; safe while the server runs.",
    )
    add_db(p)
    p.add_argument("--out", type=Path, required=True, help="the backup file (replaced)")
    args = p.parse_args(argv)
    if _refused_url("backup", args.db):
        return EXIT_FAILED
    try:
        report = backup(Path(args.db), args.out)
    except (StoreDamaged, FileNotFoundError, ValueError) as e:
        print(f"ephe-server backup: {e}", file=sys.stderr)
        return EXIT_FAILED
    print(
        f"{report.out}: {report.bytes} bytes, {report.experiments} experiments, schema "
        f"{report.schema_version}, checked, in {report.seconds:.2f} s"
    )
    return EXIT_OK


COMMANDS = {"check": check_command, "backup": backup_command}


def _store_problem(settings: Settings) -> str | None:
    """Why the store cannot be served (damaged, of something else, unreachable), if so; the
    lifespan checks again, this says it without a traceback."""
    from server.store import Store
    from server.store.faults import DRIVER_ERRORS
    from server.store.integrity import StoreDamaged

    try:
        Store(settings.db_url or settings.db_path).dialect.check()
    except StoreDamaged as e:
        return str(e)
    except DRIVER_ERRORS as e:  # PostgreSQL unreachable, or the credentials refused
        return f"cannot open the database: {e}".strip()
    return None


def settings_from(args: argparse.Namespace) -> Settings:
    """The service's settings from the parsed command line (and the environment under it)."""
    return Settings(
        host=args.host,
        port=args.port,
        token=args.token,
        default_lease_seconds=args.lease_seconds,
        synchronous=args.synchronous,
        allowed_hosts=tuple(args.allowed_host or ()),
        allowed_origins=tuple(args.allowed_origin or ()),
        header_timeout_s=args.header_timeout,
        **db_location(str(args.db)),  # type: ignore[arg-type]
    )


def serve(args: argparse.Namespace) -> int:
    configure_from(args)
    settings = settings_from(args)
    try:
        settings.check_exposure()
    except ExposureError as e:
        return usage_error("ephe-server", str(e))
    problem = _store_problem(settings)
    if problem is not None:
        print(f"ephe-server: {problem}", file=sys.stderr)
        return EXIT_FAILED
    # Numeric work here is small per call; BLAS threads only fight the web loop for the 2 cores.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    # The web loop and the group-commit writer hand requests back and forth; with Python's
    # default 5 ms GIL switch interval each hand-off can stall behind the other thread.
    sys.setswitchinterval(0.0001)
    import uvicorn

    from server.app import create_app
    from server.serving import raise_open_files_limit, uvicorn_config

    app = create_app(settings)
    # numpy, scipy and cma leave some hundred thousand long-lived objects; a full collection
    # walks them all and held the GIL for ~100 ms under load (the p99 lease latency at 32
    # clients). Frozen, they are never scanned again; what requests allocate still is.
    gc.collect()
    gc.freeze()
    raise_open_files_limit()
    config = uvicorn_config(
        app,
        settings,
        log_level=args.log_level,
        # uvicorn's loggers go through the handler configure_from set (text or JSON lines)
        log_config=None,
        access_log=False,
        # Event-stream clients never hang up on their own: give open requests this long to
        # finish on SIGTERM/Ctrl-C, then close them so the store shuts down cleanly.
        timeout_graceful_shutdown=3,
    )
    uvicorn.Server(config).run()
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in COMMANDS:
        command = COMMANDS[argv[0]]
        return needs_extra("ephe-server", "server", lambda: command(argv[1:]))
    args = build_parser().parse_args(argv)
    return needs_extra("ephe-server", "server", lambda: serve(args))


if __name__ == "__main__":
    sys.exit(main())
