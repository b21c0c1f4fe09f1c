"""``ephe-agent bridge``: lease θ, run it on the robot, journal the episode, post its return.

    ephe-agent bridge --server URL --experiment ID --imu ws://PHONE:PORT --serial /dev/ttyUSB0
                      [--camera 0|URL] [--journal PATH] [--no-prompt] ...

The cycle, one sample at a time (a robot runs one episode at a time):

1. Post any journaled episode the server has not acknowledged (after a crash or an outage).
2. Lease one sample. Tell the operator where to put the robot (the approach task's start
   positions X1–X4 change every five episodes: the sample's index n in its iteration starts at
   X_{(n // 5) % 4 + 1}, as agent/tasks/approach.py's :func:`start_index`) and wait for Enter,
   or for ``--place-timeout``; ``--no-prompt`` skips the wait, ``--place-url`` POSTs the start
   (its label and pose) to a placing service instead (the virtual robot's ``/place``).
3. Wait until every sensor is fresh, take the gyroscope's bias from the robot lying still on
   its bumper, run the 60 s episode while a thread renews the lease and another streams the
   pose to the dashboard.
4. Stop the motors, append the episode to the journal (fsync), post it; rest (4 s by default,
   the paper's) so the robot lies back on its bumper.

An episode the safety checks aborted for a fault of the setup (a stale sensor, a loop that
missed its deadlines) is journaled as aborted and its sample run again once the sensors are
fresh; Ctrl-C (or SIGTERM) stops the motors within one tick, journals the episode as aborted
and quits. The motor board's watchdog stops the motors if the bridge itself dies.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from agent.bridge.episode import (
    DT,
    EPISODE_SECONDS,
    ApproachingTask,
    EpisodeResult,
    EpisodeSettings,
    EpisodeTask,
    Rig,
    StandingTask,
    run_episode,
    sensors_fresh,
)
from agent.bridge.journal import ABORTED, ACCEPTED, FINISHED, REFUSED, Journal
from agent.bridge.lease_keeper import LeaseKeeper
from agent.bridge.telemetry import TelemetrySender
from agent.bridge.ticker import LOOP_PRIORITY, SENSOR_PRIORITY, request_realtime
from agent.client import Backoff, LearnerClient, Refused, Unreachable
from agent.tasks.approach import PARAM_NAMES as APPROACH_PARAMS
from agent.tasks.approach import START_POSITIONS, ApproachModel, StartPosition, start_index
from agent.tasks.approach import TASK_ID as APPROACH_TASK_ID
from agent.tasks.balancer_hw import PARAM_NAMES as STANDING_PARAMS
from agent.tasks.balancer_hw import TASK_ID as STANDING_TASK_ID
from agent.vision.blob import RED, BlobParams, HsvRange
from agent.vision.readout import ReadoutParams

#: s, the paper's rest between hardware episodes ("rested for 4 s … to recover its resting
#: angle")
REST_SECONDS = 4.0
#: s, how long a gyroscope window at rest is used for the bias estimate
BIAS_WINDOW = 1.0


@dataclass(frozen=True)
class Placement:
    """Where the operator puts the robot before an episode."""

    name: str  # e.g. "X2", or "rest" for the standing task
    text: str  # what the operator is told
    pose: dict[str, float]  # for a placing service: px, py (m), psi (rad), side


#: The tasks the bridge runs on the robot and the θ each takes.
TASK_PARAMS: dict[str, tuple[str, ...]] = {
    STANDING_TASK_ID: STANDING_PARAMS,
    APPROACH_TASK_ID: APPROACH_PARAMS,
}


def task_ids() -> tuple[str, ...]:
    return tuple(TASK_PARAMS)


def uses_camera(task_id: str) -> bool:
    return task_id == APPROACH_TASK_ID


def make_task(task_id: str, theta: list[float]) -> EpisodeTask:
    if task_id == STANDING_TASK_ID:
        return StandingTask(theta)
    if task_id == APPROACH_TASK_ID:
        return ApproachingTask(theta)
    raise ValueError(f"the bridge runs tasks {', '.join(task_ids())}, not {task_id!r}")


def start_text(start: StartPosition) -> str:
    """Where a start of Figure 13 is, for the operator: the target at the arena's origin."""
    dx, dy = -start.px, -start.py
    distance = math.hypot(dx, dy)
    bearing = math.degrees(math.atan2(dy, dx) - start.psi)
    bearing = (bearing + 180.0) % 360.0 - 180.0
    if abs(bearing) < 1.0:
        where = "dead ahead"
    elif abs(bearing) > 179.0:
        where = "directly behind it"
    else:
        where = f"{abs(bearing):.0f}° to its {'left' if bearing > 0 else 'right'}"
    return (
        f"{start.label}: resting on its front bumper, its axle's midpoint {distance:.2f} m from "
        f"the target ball, the target {where}; facing the arena's +x, as at every start "
        f"(the direction from X2 to the target)"
    )


def placement_for(task_id: str, index: int) -> Placement:
    """Where episode ``index`` (the sample's number in its iteration) starts.

    The standing task starts every episode resting on the front bumper, wherever it is. The
    approach task starts at X_{(n // 5) % 4 + 1} (agent/tasks/approach.py, the paper's start
    changed every five episodes), the target ball at the arena's origin.
    """
    if task_id == APPROACH_TASK_ID:
        start = START_POSITIONS[int(start_index(np.array([index]))[0])]
        return Placement(
            start.label,
            start_text(start),
            {"px": start.px, "py": start.py, "psi": start.psi, "side": 1.0},
        )
    return Placement(
        "rest",
        "let the robot rest on its front bumper (spring arms on), clear of obstacles",
        {"side": 1.0},
    )


def check_experiment(experiment: dict[str, Any]) -> str:
    """The experiment's task if the bridge can run it; ValueError saying why not otherwise."""
    task_id = str(experiment["task"])
    if task_id not in TASK_PARAMS:
        raise ValueError(
            f"experiment {experiment['id']} runs task {task_id!r}; the robot bridge runs "
            f"{', '.join(task_ids())}"
        )
    want = TASK_PARAMS[task_id]
    names = list(experiment["param_names"])
    if len(names) != len(want):
        raise ValueError(
            f"experiment {experiment['id']} has {len(names)} parameters "
            f"[{', '.join(map(str, names))}]; task {task_id!r} takes θ of {len(want)}: "
            f"[{', '.join(want)}]"
        )
    return task_id


def blob_params(a: float | None, hsv: tuple[int, int, int, int] | None) -> BlobParams:
    """The approach task's detector: the simulated camera's calibrated ``a`` and the red range
    unless given (docs/real-robot.md, "Camera colour and a")."""
    model = ApproachModel()
    readout = model.readout if a is None else ReadoutParams(a=a, D_max=model.readout.D_max)
    color = RED if hsv is None else HsvRange(hsv[0], hsv[1], sat_low=hsv[2], val_low=hsv[3])
    return BlobParams(readout=readout, color=color)


def replay(journal: Journal, client: Any, agent: str, say: Callable[[str], None]) -> int:
    """Post every finished, unacknowledged episode once; return how many the server answered.

    An accepted or refused (4xx) post is acknowledged in the journal; an unreachable server
    leaves the rest pending for the next replay.
    """
    answered = 0
    for record in journal.pending():
        key, sample_id = str(record["key"]), int(record["sample_id"])
        try:
            client.post_result(
                sample_id,
                float(record["return"]),
                agent=record.get("agent", agent),
                trajectory=record.get("trajectory"),
                metrics=record.get("metrics") or {},
            )
            journal.ack(key, sample_id, ACCEPTED)
            say(f"posted episode of sample {sample_id}: return {record['return']:.6g}")
        except Refused as e:
            journal.ack(key, sample_id, REFUSED, e.detail)
            say(f"the server refused the episode of sample {sample_id}: {e.detail}")
        except Unreachable:
            break
        answered += 1
    return answered


class Operator:
    """Tells the operator where to put the robot and waits for Enter (or a timeout)."""

    def __init__(self, prompt: bool, timeout: float | None, place_url: str | None) -> None:
        self.prompt = prompt
        self.timeout = timeout
        self.place_url = place_url

    def place(self, placement: Placement, say: Callable[[str], None]) -> None:
        if self.place_url:
            body = {"start": placement.name, **placement.pose}
            r = httpx.post(self.place_url, json=body, timeout=10.0)
            r.raise_for_status()
            say(f"placed the robot at {placement.name} through {self.place_url}")
            return
        say(f"place the robot: {placement.text}")
        if not self.prompt:
            return
        say("press Enter when it is in place" + (f" ({self.timeout:g} s)" if self.timeout else ""))
        done = threading.Event()

        def wait_enter() -> None:
            sys.stdin.readline()
            done.set()

        threading.Thread(target=wait_enter, daemon=True).start()
        done.wait(self.timeout)


class Bridge:
    def __init__(self, args: argparse.Namespace, rig: Rig, client: LearnerClient) -> None:
        self.args = args
        self.rig = rig
        self.client = client
        self.journal = Journal(args.journal)
        self.agent = args.agent or f"bridge-{os.uname().nodename}-{os.getpid()}"
        self.stop = threading.Event()
        self.settings = EpisodeSettings(seconds=args.episode_seconds, dt=DT)
        self.operator = Operator(not args.no_prompt, args.place_timeout, args.place_url)
        self.finished = 0
        self.lease_interval = 40.0
        # Clients are made once, up front: making one loads the TLS certificates, which holds
        # the interpreter for tens of milliseconds, too long to happen near an episode.
        self.keeper_client = LearnerClient(
            args.server, token=args.token, timeout=5.0, backoff=Backoff(give_up_after=0)
        )

    def say(self, text: str) -> None:
        if not self.args.quiet:
            print(f"bridge: {text}", file=sys.stderr, flush=True)

    def wait_for_sensors(self, timeout: float | None = None) -> bool:
        start = time.monotonic()
        told = ""
        while not self.stop.is_set():
            missing = sensors_fresh(self.rig, self.settings.limits, time.monotonic())
            if missing is None:
                return True
            if missing != told:
                self.say(f"waiting for the {missing} to report")
                told = missing
            if timeout is not None and time.monotonic() - start > timeout:
                return False
            self.stop.wait(0.05)
        return False

    def calibrate(self, timeout: float = 5.0) -> None:
        """Wait (up to ``timeout``) for the robot to lie still, then calibrate the IMU at rest."""
        tilt = getattr(self.rig.imu, "tilt", None)
        if tilt is None:
            return
        end = time.monotonic() + timeout
        est = tilt.calibrate_at_rest()
        while not est.still and time.monotonic() < end and not self.stop.is_set():
            self.stop.wait(0.1)
            est = tilt.calibrate_at_rest()
        if est.still:
            self.say(
                "gyroscope bias at rest: "
                + ", ".join(f"{b:+.4f}" for b in est.bias)
                + f" rad/s ({est.samples} samples)"
            )
        else:
            self.say(
                f"the robot did not lie still within {timeout:g} s; keeping the previous "
                f"gyroscope bias (rate SD up to {max(est.sd):.3f} rad/s)"
            )

    def run(self, experiment: dict[str, Any]) -> int:
        task_id = check_experiment(experiment)
        eid = int(experiment["id"])
        self.lease_interval = self.args.lease_interval or max(
            1.0, float(experiment.get("lease_seconds", 120.0)) / 3.0
        )
        telemetry = TelemetrySender(
            lambda: LearnerClient(
                self.args.server,
                token=self.args.token,
                timeout=1.0,
                backoff=Backoff(give_up_after=0.0),
            ),
            eid,
            self.agent,
        ).start()
        telemetry.ready.wait(10.0)
        sample: dict[str, Any] | None = None
        try:
            replay(self.journal, self.client, self.agent, self.say)
            while not self.stop.is_set():
                if self.args.episodes is not None and self.finished >= self.args.episodes:
                    break
                replay(self.journal, self.client, self.agent, self.say)
                if sample is None:
                    lease = self.client.lease(eid, 1, self.agent, wait=10.0)
                    if lease["next"] == "stop":
                        self.say(f"experiment {eid} is finished")
                        break
                    if not lease["samples"]:
                        self.stop.wait(min(float(lease.get("retry_after") or 1.0), 5.0))
                        continue
                    sample = lease["samples"][0]
                assert sample is not None
                placement = placement_for(task_id, int(sample["index"]))
                self.operator.place(placement, self.say)
                if not self.wait_for_sensors():
                    break
                self.calibrate()
                result = self.episode(task_id, sample, placement, telemetry)
                self.record(experiment, sample, result)
                if result.counted:
                    sample = None
                elif result.stop_reason == "interrupted":
                    break
                self.rest()
        except (Unreachable, KeyboardInterrupt):
            pass
        finally:
            self.rig.board.stop_motors()
            telemetry.close()
            self.keeper_client.close()
        return 0

    def episode(
        self,
        task_id: str,
        sample: dict[str, Any],
        placement: Placement,
        telemetry: TelemetrySender,
    ) -> EpisodeResult:
        task = make_task(task_id, list(sample["theta"]))
        self.say(
            f"episode: sample {sample['id']} (iteration {sample['iteration']}, "
            f"index {sample['index']}), θ = [{', '.join(f'{v:.4g}' for v in sample['theta'])}]"
        )
        dropped, failed = telemetry.dropped, telemetry.failed
        with LeaseKeeper(self.keeper_client, int(sample["id"]), self.agent, self.lease_interval):
            # Starting threads and the calls before may have kept the sensor readers waiting.
            self.wait_for_sensors()
            result = run_episode(
                task,
                self.rig,
                self.settings,
                interrupted=self.stop.is_set,
                telemetry=telemetry.offer,
                meta=episode_meta(placement),
            )
        m = result.metrics
        m["telemetry_dropped"] = telemetry.dropped - dropped
        m["telemetry_failed"] = telemetry.failed - failed
        self.say(
            f"return {result.ret:g} in {m['seconds']} s"
            + (f", stopped: {result.stop_reason}" if result.stop_reason else "")
            + f"; period p50 {m.get('period_p50_ms', math.nan):.3f} ms, "
            f"p99 {m.get('period_p99_ms', math.nan):.3f} ms, missed {m['missed_deadlines']}"
            + (
                f"; camera {m['camera_frames']} frames, every "
                f"{_ms(m.get('camera_interval_p50_ms'))} ms (p50), detection "
                f"{_ms(m.get('detect_p50_ms'))} ms, target seen "
                f"{100.0 * m['visible_fraction']:.0f}% of ticks"
                if "camera_frames" in m
                else ""
            )
        )
        return result

    def record(self, experiment: dict[str, Any], sample: dict[str, Any], r: EpisodeResult) -> None:
        key = uuid.uuid4().hex
        self.journal.episode(
            {
                "key": key,
                "status": FINISHED if r.counted else ABORTED,
                "experiment_id": int(experiment["id"]),
                "task": experiment["task"],
                "sample_id": int(sample["id"]),
                "iteration": int(sample["iteration"]),
                "index": int(sample["index"]),
                "theta": list(sample["theta"]),
                "agent": self.agent,
                "return": r.ret,
                "stop_reason": r.stop_reason,
                "metrics": r.metrics,
                "trajectory": r.trajectory.to_json(),
                "wall_time": time.time(),
            }
        )
        if r.counted:
            self.finished += 1
            replay(self.journal, self.client, self.agent, self.say)
        else:
            self.say(f"episode aborted ({r.stop_reason}): journaled, sample to be run again")

    def rest(self) -> None:
        end = time.monotonic() + self.args.rest_seconds
        while not self.stop.is_set() and time.monotonic() < end:
            self.rig.board.stop_motors()
            self.stop.wait(min(0.05, max(0.0, end - time.monotonic())))


def episode_meta(placement: Placement) -> dict[str, Any]:
    """The start's label (and for the approach task its pose), for the metrics and trajectory."""
    meta: dict[str, Any] = {"start": placement.name}
    if "px" in placement.pose:
        meta["start_pose"] = {k: placement.pose[k] for k in ("px", "py", "psi")}
    return meta


def _ms(value: float | None) -> str:
    return "–" if value is None else f"{value:.1f}"


# -- the command ---------------------------------------------------------------------------


def add_bridge(sub: Any) -> None:
    p = sub.add_parser("bridge", help="run an experiment's episodes on a real (or virtual) robot")
    p.add_argument("--server", default=os.environ.get("EPHE_SERVER", "http://127.0.0.1:8000"))
    p.add_argument("--token", default=os.environ.get("EPHE_TOKEN"))
    p.add_argument("--experiment", type=int, required=True)
    p.add_argument("--imu", required=True, help="SensorServer address, ws://PHONE:PORT")
    p.add_argument("--serial", required=True, help="the motor board's serial port")
    p.add_argument("--baud", type=int, default=115200)
    p.add_argument(
        "--camera", default=None, help="camera device index or stream URL (approach task)"
    )
    p.add_argument(
        "--camera-a",
        type=float,
        default=None,
        help="D = a/√S's scale (S in frame widths²); default: the model camera's",
    )
    p.add_argument(
        "--camera-hsv",
        type=int,
        nargs=4,
        default=None,
        metavar=("HUE_LOW", "HUE_HIGH", "SAT_LOW", "VAL_LOW"),
        help="the target's OpenCV HSV range (hue wraps if low > high); default 170 10 100 60",
    )
    p.add_argument(
        "--journal", type=Path, default=Path("bridge-journal.jsonl"), help="episode journal"
    )
    p.add_argument("--no-prompt", action="store_true", help="do not wait for the operator")
    p.add_argument("--place-timeout", type=float, default=None, help="s to wait for Enter")
    p.add_argument("--place-url", default=None, help="POST the start pose here instead")
    p.add_argument("--episode-seconds", type=float, default=EPISODE_SECONDS)
    p.add_argument("--rest-seconds", type=float, default=REST_SECONDS)
    p.add_argument("--episodes", type=int, default=None, help="stop after this many episodes")
    p.add_argument("--lease-interval", type=float, default=None, help="s between lease renewals")
    p.add_argument("--agent", default=None, help="agent name (default bridge-<host>-<pid>)")
    p.add_argument("--watchdog-ms", type=int, default=100, help="the board's watchdog timeout")
    p.add_argument("--counts-per-rev", type=int, default=None, help="override the board's")
    p.add_argument("--motor-sign", type=int, nargs=2, default=(1, 1), metavar=("L", "R"))
    p.add_argument("--encoder-sign", type=int, nargs=2, default=(1, 1), metavar=("L", "R"))
    p.add_argument(
        "--realtime",
        action="store_true",
        help="SCHED_FIFO (Linux): the control loop above the bridge's other threads, and all "
        "of them above normal processes",
    )
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_bridge)


def open_rig(args: argparse.Namespace, task_id: str) -> Rig:
    from agent.bridge.imu import ImuStream
    from agent.bridge.motor_board import COUNTS_PER_REV, MotorBoard, WheelConfig

    wheels = WheelConfig(
        counts_per_rev=args.counts_per_rev or COUNTS_PER_REV,
        motor_sign=(int(args.motor_sign[0]), int(args.motor_sign[1])),
        encoder_sign=(int(args.encoder_sign[0]), int(args.encoder_sign[1])),
    )
    imu = ImuStream(args.imu).start()
    board = MotorBoard.open(args.serial, args.baud, wheels)
    info = board.start(watchdog_ms=args.watchdog_ms)
    if args.counts_per_rev:
        board.wheels = wheels
    print(
        f"bridge: motor board v{info.version}: {board.wheels.counts_per_rev} counts/rev, "
        f"watchdog {info.watchdog_ms} ms, reports every {info.report_period_us} µs",
        file=sys.stderr,
        flush=True,
    )
    camera = None
    if uses_camera(task_id):
        from agent.bridge.camera_source import CameraSource

        params = blob_params(args.camera_a, args.camera_hsv)
        camera = CameraSource(args.camera, params).start()
        c = params.color
        print(
            f"bridge: camera {args.camera}: a = {params.readout.a:.5g}, HSV hue "
            f"{c.hue_low}–{c.hue_high}, saturation ≥ {c.sat_low}, value ≥ {c.val_low}",
            file=sys.stderr,
            flush=True,
        )
    return Rig(imu=imu, board=board, camera=camera)


def cmd_bridge(args: argparse.Namespace) -> int:
    # Other threads (sensor readers, telemetry) must hand the GIL back quickly to the loop.
    sys.setswitchinterval(0.0005)
    stop = threading.Event()
    interrupts = 0

    def on_signal(signum: int, frame: Any) -> None:
        nonlocal interrupts
        interrupts += 1
        stop.set()
        if interrupts > 1:
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    client = LearnerClient(args.server, token=args.token, should_stop=stop.is_set)
    try:
        experiment = client.experiment(args.experiment)
        task_id = check_experiment(experiment)
        if uses_camera(task_id) and args.camera is None:
            raise ValueError(
                f"task {task_id!r} needs the camera: pass --camera 0 (a device index) or "
                "--camera URL (an MJPEG stream, e.g. the phone's IP-camera app)"
            )
        if uses_camera(task_id):
            blob_params(args.camera_a, args.camera_hsv)  # refuses a bad range or scale
    except (Refused, ValueError) as e:
        print(f"ephe-agent bridge: {e}", file=sys.stderr)
        return 2
    except Unreachable as e:
        print(f"ephe-agent bridge: {e}", file=sys.stderr)
        return 1
    if args.realtime:
        # before the robot is opened: its reader threads inherit the sensor priority
        problem = request_realtime(SENSOR_PRIORITY)
        print(
            f"bridge: under SCHED_FIFO, the control loop at {LOOP_PRIORITY} during episodes, "
            f"its sensor and network threads at {SENSOR_PRIORITY}"
            if problem is None
            else f"bridge: no real-time priority ({problem}); running at normal priority",
            file=sys.stderr,
            flush=True,
        )
    try:
        rig = open_rig(args, task_id)
    except (OSError, TimeoutError, ValueError) as e:
        print(f"ephe-agent bridge: cannot open the robot: {e}", file=sys.stderr)
        return 1
    bridge = Bridge(args, rig, client)
    bridge.stop = stop
    try:
        status = bridge.run(experiment)
    finally:
        rig.board.stop_motors()
        close = getattr(rig.board, "close", None)
        if close is not None:
            close()
        for part in (rig.imu, rig.camera):
            stopper = getattr(part, "stop", None)
            if stopper is not None:
                stopper()
        client.close()
    print(json.dumps({"finished": bridge.finished}), flush=True)
    return status
