"""``ephe-agent``: the agents of ephe-lab.

ephe-agent sim --server URL --experiment ID [--workers K] [--batch B]
ephe-agent run --task cartpole [--method ephe-cw-mirrored] [--server URL] ...
ephe-agent create --task cartpole --method ephe-ab-mean --name NAME   (prints the id)
ephe-agent bridge --server URL --experiment ID --imu ws://PHONE:PORT --serial /dev/ttyUSB0 ...
ephe-agent virtual-robot [--imu-port P] [--serial-link PATH] [--camera-port P] [--task T]
ephe-agent camera-check --camera 0|URL [--distance 0.5] [--save view.png]
"""

from __future__ import annotations

import argparse
import sys

from agent.commands import bridge as bridge_command
from agent.commands import camera_check, create, sim, virtual_robot
from ephe.contract.version import version_line


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ephe-agent", description="Agents that run episodes for an ephe-lab learner."
    )
    parser.add_argument("--version", action="version", version=version_line("ephe-agent"))
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sim.add(sub)
    create.add_run(sub)
    create.add_create(sub)
    bridge_command.add_bridge(sub)
    virtual_robot.add_virtual_robot(sub)
    camera_check.add_camera_check(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    result: int = args.func(args)
    return result


if __name__ == "__main__":
    sys.exit(main())
