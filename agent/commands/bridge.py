"""``ephe-agent bridge``: run an experiment's episodes on the real (or virtual) robot.

    ephe-agent bridge --server URL --experiment ID --imu ws://PHONE:PORT --serial /dev/ttyUSB0
                      [--camera 0|URL] [--journal PATH] [--no-prompt] ...

The arguments become a :class:`~agent.bridge.config.BridgeConfig`; the cycle is
agent/bridge/bridge.py's. Exit status (:mod:`ephe.contract.exits`): 0 when done, 2 for an
experiment the bridge cannot run or a bad argument (before anything is opened), 3 when the
server refuses, 4 when it is unreachable, 1 when the robot cannot be opened (a phone streaming
too slowly, a board that does not answer).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import signal
import sys
import threading
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

from agent.bridge.bridge import Bridge
from agent.bridge.config import BridgeConfig
from agent.bridge.rig import close_rig, open_rig
from agent.bridge.robot_tasks import RobotTask, blob_params, check_experiment
from agent.bridge.ticker import LOOP_PRIORITY, SENSOR_PRIORITY, request_realtime
from agent.commands.camera_check import add_detector
from agent.commands.common import add_server, exit_status
from ephe.client import LearnerClient, RetryPolicy, ServerError, ServerUnreachable
from ephe.contract.exits import EXIT_FAILED, EXIT_USAGE

log = logging.getLogger("ephe.agent.bridge")

_D = {f.name: f.default for f in fields(BridgeConfig)}


def add_bridge(sub: Any) -> None:
    p = sub.add_parser("bridge", help="run an experiment's episodes on a real (or virtual) robot")
    add_server(p)
    p.add_argument("--experiment", type=int, required=True, help="experiment id (required)")
    p.add_argument("--imu", required=True, help="SensorServer address, ws://PHONE:PORT")
    p.add_argument("--serial", required=True, help="the motor board's serial port")
    p.add_argument("--baud", type=int, default=_D["baud"], help="the serial port's baud rate")
    p.add_argument("--camera", default=None, help="camera index or stream URL (approach task)")
    add_detector(p)
    p.add_argument("--journal", type=Path, default=_D["journal"], help="episode journal")
    p.add_argument("--no-prompt", action="store_true", help="do not wait for the operator")
    p.add_argument("--place-timeout", type=float, default=None, help="s to wait for Enter")
    p.add_argument("--place-url", default=None, help="POST the start pose here instead")
    p.add_argument(
        "--episode-seconds", type=float, default=_D["episode_seconds"], help="s, one episode"
    )
    p.add_argument(
        "--rest-seconds", type=float, default=_D["rest_seconds"], help="s of rest between episodes"
    )
    p.add_argument("--episodes", type=int, default=None, help="stop after this many samples")
    p.add_argument("--lease-interval", type=float, default=None, help="s between lease renewals")
    p.add_argument("--agent", default=None, help="agent name (default bridge-<host>-<pid>)")
    p.add_argument("--watchdog-ms", type=int, default=_D["watchdog_ms"], help="board watchdog")
    p.add_argument("--counts-per-rev", type=int, default=None, help="override the board's")
    for part, flips in (("motor", "a motor's direction"), ("encoder", "an encoder's count")):
        p.add_argument(
            f"--{part}-sign",
            type=int,
            nargs=2,
            default=(1, 1),
            metavar=("L", "R"),
            help=f"+1 or -1 per wheel: flips {flips}",
        )
    p.add_argument(
        "--realtime",
        action="store_true",
        help="SCHED_FIFO (Linux): the control loop above the bridge's other threads, and all "
        "of them above normal processes",
    )
    p.set_defaults(func=cmd_bridge)


def config_from(args: argparse.Namespace) -> BridgeConfig:
    """The bridge's configuration from its parsed arguments (ValueError for a bad one)."""
    hsv = args.camera_hsv
    return BridgeConfig(
        server=args.server,
        experiment=args.experiment,
        imu=args.imu,
        serial=args.serial,
        token=args.token,
        baud=args.baud,
        camera=args.camera,
        camera_a=args.camera_a,
        camera_hsv=None if hsv is None else (int(hsv[0]), int(hsv[1]), int(hsv[2]), int(hsv[3])),
        journal=args.journal,
        prompt=not args.no_prompt,
        place_timeout=args.place_timeout,
        place_url=args.place_url,
        episode_seconds=args.episode_seconds,
        rest_seconds=args.rest_seconds,
        episodes=args.episodes,
        lease_interval=args.lease_interval,
        agent=args.agent,
        watchdog_ms=args.watchdog_ms,
        counts_per_rev=args.counts_per_rev,
        motor_sign=(int(args.motor_sign[0]), int(args.motor_sign[1])),
        encoder_sign=(int(args.encoder_sign[0]), int(args.encoder_sign[1])),
        realtime=args.realtime,
        quiet=args.quiet,
    )


def _say(text: str) -> None:
    log.info(text)


def _check(config: BridgeConfig, experiment: Mapping[str, Any]) -> RobotTask:
    """The experiment's task, refusing what the bridge cannot run before opening anything."""
    task = check_experiment(experiment)
    if task.uses_camera and config.camera is None:
        raise ValueError(
            f"task {task.task_id!r} needs the camera: pass --camera 0 (a device index) or "
            "--camera URL (an MJPEG stream, e.g. the phone's IP-camera app)"
        )
    if task.uses_camera:
        blob_params(config.camera_a, config.camera_hsv)  # refuses a bad range or scale
    return task


def _signals(stop: threading.Event) -> None:
    interrupts = 0

    def on_signal(signum: int, frame: Any) -> None:
        nonlocal interrupts
        interrupts += 1
        stop.set()
        if interrupts > 1:
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)


def _realtime() -> None:
    # before the robot is opened: its reader threads inherit the sensor priority
    problem = request_realtime(SENSOR_PRIORITY)
    _say(
        f"under SCHED_FIFO, the control loop at {LOOP_PRIORITY} during episodes, "
        f"its sensor and network threads at {SENSOR_PRIORITY}"
        if problem is None
        else f"no real-time priority ({problem}); running at normal priority"
    )


def cmd_bridge(args: argparse.Namespace) -> int:
    # Other threads (sensor readers, telemetry) must hand the GIL back quickly to the loop.
    sys.setswitchinterval(0.0005)
    stop = threading.Event()
    _signals(stop)
    try:
        config = config_from(args)
    except ValueError as e:
        log.error("%s", e)
        return EXIT_USAGE
    # a robot's bridge rides out a learner's restart: its calls retry until answered or stopped
    retry = RetryPolicy(budget=math.inf)
    client = LearnerClient(config.server, token=config.token, retry=retry, should_stop=stop.is_set)
    try:
        experiment = client.experiment(config.experiment)
        task = _check(config, experiment)
    except (ServerError, ServerUnreachable, ValueError) as e:
        log.error("%s", e)
        return exit_status(e)
    if config.realtime:
        _realtime()
    try:
        rig = open_rig(config, task.uses_camera, _say)
    except (OSError, TimeoutError, ValueError) as e:
        log.error("cannot open the robot: %s", e)
        return EXIT_FAILED
    bridge = Bridge(config, rig, client)
    bridge.stop = stop
    try:
        status = bridge.run(experiment)
    finally:
        close_rig(rig)
        client.close()
    print(json.dumps({"finished": bridge.finished}), flush=True)
    return status
