"""``ephe-agent``: the agents of ephe-lab.

ephe-agent sim --server URL --experiment ID [--workers K] [--batch B]
ephe-agent run --task cartpole [--method ephe-cw-mirrored] [--server URL] ...
ephe-agent create --task cartpole --method ephe-ab-mean --name NAME   (prints the id)
ephe-agent bridge --server URL --experiment ID --imu ws://PHONE:PORT --serial /dev/ttyUSB0 ...
ephe-agent virtual-robot [--imu-port P] [--serial-link PATH] [--camera-port P] [--task T]
ephe-agent camera-check --camera 0|URL [--distance 0.5] [--save view.png]
ephe-agent list [--status S] [--task T] [--tag T] [--search TEXT] [--archived only] [--json]
ephe-agent export ID [--format csv|jsonl] [--table samples|updates] [--out FILE]
ephe-agent label ID [--name N] [--tag T ...] [--no-tags] [--note TEXT]
ephe-agent archive ID | unarchive ID | delete ID [--force]

Every option, default, environment variable and exit status: docs/cli.md. The subcommands'
modules are imported when the parser is built, inside :func:`needs_extra`, so that a missing
``agent`` extra is one clear line.
"""

from __future__ import annotations

import sys

from ephe.cli.extras import needs_extra
from ephe.cli.logs import configure_from
from ephe.cli.options import Parser
from ephe.contract.version import version_line


def build_parser() -> Parser:
    # A subcommand is a module with add*(subparsers) and a func default: one line each here.
    from agent.commands import (
        bridge,
        camera_check,
        create,
        export,
        lifecycle_cmd,
        list_cmd,
        sim,
        virtual_robot,
    )

    parser = Parser(
        prog="ephe-agent", description="Agents that run episodes for an ephe-lab learner."
    )
    parser.add_argument("--version", action="version", version=version_line("ephe-agent"))
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sim.add(sub)
    create.add_run(sub)
    create.add_create(sub)
    bridge.add_bridge(sub)
    virtual_robot.add_virtual_robot(sub)
    camera_check.add_camera_check(sub)
    list_cmd.add_parser(sub)
    export.add_parser(sub)
    lifecycle_cmd.add_parsers(sub)
    return parser


def run(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    configure_from(args, quiet=getattr(args, "quiet", False))
    result: int = args.func(args)
    return result


def main(argv: list[str] | None = None) -> int:
    return needs_extra("ephe-agent", "agent", lambda: run(argv))


if __name__ == "__main__":
    sys.exit(main())
