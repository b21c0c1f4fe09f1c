"""``ephe-agent virtual-robot``: the simulated balancer in real time behind the real robot's
IMU, serial and camera protocols (agent/bridge/virtual_robot/)."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from agent.bridge.virtual_robot import TASKS, VirtualRobot, VirtualRobotConfig
from ephe.cli.logs import add_logging

log = logging.getLogger("ephe.agent.virtual_robot")

_DEFAULTS = VirtualRobotConfig()


def add_virtual_robot(sub: Any) -> None:
    p = sub.add_parser(
        "virtual-robot",
        help="the simulated balancer in real time behind the real robot's IMU, serial and camera",
    )
    p.add_argument("--imu-port", type=int, default=8081, help="SensorServer WebSocket port")
    p.add_argument("--camera-port", type=int, default=8082, help="MJPEG camera and control port")
    p.add_argument("--serial-link", type=Path, default=None, help="symlink to the pty's path")
    p.add_argument(
        "--task",
        choices=TASKS,
        default=_DEFAULTS.task,
        help="the world: approach puts the target at the origin and knows the starts X1–X4",
    )
    p.add_argument(
        "--physics-hz", type=float, default=_DEFAULTS.physics_hz, help="physics steps per second"
    )
    p.add_argument(
        "--imu-hz",
        type=float,
        default=_DEFAULTS.imu_hz,
        help="IMU events per second (SensorServer's sampling rate; the app's default is 5)",
    )
    p.add_argument(
        "--camera-fps",
        type=float,
        default=_DEFAULTS.camera_fps,
        help="frames per second (a frame every 30 ms)",
    )
    p.add_argument(
        "--camera-width", type=int, default=_DEFAULTS.camera_width, help="frame width, pixels"
    )
    p.add_argument("--seed", type=int, default=_DEFAULTS.seed, help="the sensor noise's seed")
    add_logging(p)
    p.set_defaults(func=cmd_virtual_robot)


def cmd_virtual_robot(args: argparse.Namespace) -> int:
    # The physics thread (which also writes the encoder reports) must get the interpreter back
    # quickly from the camera's renderer and the servers' threads, as the bridge's loop does.
    sys.setswitchinterval(0.0005)
    config = VirtualRobotConfig(
        physics_hz=args.physics_hz,
        imu_hz=args.imu_hz,
        camera_fps=args.camera_fps,
        camera_width=args.camera_width,
        task=args.task,
        seed=args.seed,
    )
    robot = VirtualRobot(config).start(args.imu_port, args.camera_port, args.serial_link)
    stop = threading.Event()

    def on_signal(signum: int, frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    endpoints = robot.endpoints()
    # One JSON line on stdout: what a bridge (or a test) connects to.
    print(json.dumps({"ready": True, "task": args.task, **endpoints}), flush=True)
    log.info(
        "virtual robot: IMU %s, serial %s, camera %s",
        endpoints["imu"],
        endpoints["serial"],
        endpoints["camera"],
        extra=endpoints,
    )
    try:
        while not stop.wait(0.5):
            pass
    finally:
        robot.stop()
    return 0
