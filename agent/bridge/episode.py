"""One robot episode: the paper's 200 Hz switching controller on the real (or virtual) robot.

Each tick (dt = 5 ms, absolute deadlines, agent/bridge/ticker.py) reads the latest fused IMU
tilt, the encoder rates and, in the approach task, the camera's (c_x, D); runs the safety
checks (agent/bridge/safety.py), which stop the motors in that same tick; then the task's
controller and reward, both imported from the simulated task so that the robot runs exactly
what was learned in simulation (:class:`StandingTask`: agent/tasks/balancer_hw.py;
:class:`ApproachingTask`: agent/tasks/approach.py); and sends both wheels' commands. It
records a decimated trajectory, offers the pose to the telemetry sender about 30 times a
second, and measures its own period.

The camera (approach task) runs at its own rate in its own thread (agent/bridge/camera_source.py);
each tick uses the newest frame's (c_x, D), so a frame's reading is held until the next frame
arrives, the robot's counterpart of the simulated task's 30 ms hold (the paper's camera "is
activated and updated every 30 ms", A.1). The episode starts with the tracker restarted (the
invisible rule's side back to +1) and waits up to the camera's staleness limit for the first
frame measured after that, as the simulated episode takes its first frame at its start. The
D ≤ 1 stop and the camera's staleness are checked on the newest frame at every tick, so a
frame that reads D ≤ 1 stops the motors in the first tick after it was measured.

The return is the sum of the rewards over the episode's 12,000 ticks (60 s). A tick the loop
missed (it woke more than a period late, and the schedule skipped it) has no observation of
its own; it is credited with the reward of the tick that runs in its place (missed at the very
end, with the last tick's), so R(h) stays on the paper's 0–12,000 scale and the ticks run plus
the ticks missed are the episode's 12,000. The number of missed ticks is in the metrics.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from agent.bridge.camera_source import CameraReading
from agent.bridge.imu import ImuReading
from agent.bridge.motor_board import EncoderReading
from agent.bridge.safety import TASK_STOPS, SafetyInputs, SafetyLimits, SafetyState, check
from agent.bridge.ticker import Ticker, loop_stats, raise_to_loop_priority
from agent.tasks.approach import PARAM_NAMES as APPROACH_PARAMS
from agent.tasks.approach import TASK_ID as APPROACH_TASK_ID
from agent.tasks.approach import ApproachPolicy, RewardParams, approach_reward
from agent.tasks.balancer_hw import (
    PARAM_NAMES as STANDING_PARAMS,
)
from agent.tasks.balancer_hw import (
    TASK_ID as STANDING_TASK_ID,
)
from agent.tasks.balancer_hw import (
    BalancerHardwarePolicy,
    upright_reward,
)
from agent.tasks.base import Trajectory

#: s, the paper's hardware control period (200 Hz)
DT = 0.005
#: s, the paper's hardware episode (12,000 steps)
EPISODE_SECONDS = 60.0
#: a robot episode's trajectory is decimated to about this many rows (as the sim worker's)
TRAJECTORY_ROWS = 500

#: Columns of a robot episode's trajectory. phi (rad), phi_dot (rad/s) as fused; vartheta
#: (rad): the wheels' rotation over the floor since the episode's start, φ minus the mean
#: encoder angle; vartheta_dot_L/R (rad/s): the encoders, the paper's ϑ̇_L, ϑ̇_R (each wheel
#: relative to the body, in the direction a positive command drives it); u_L, u_R the
#: commands sent, u their mean; r the immediate reward.
FIELDS = ("phi", "phi_dot", "vartheta", "vartheta_dot_L", "vartheta_dot_R", "u", "u_L", "u_R", "r")
CAMERA_FIELDS = ("c_x", "D", "visible")


@dataclass(frozen=True)
class Observation:
    """One tick's sensors in the controller's units (agent/tasks/balancer_hw.py)."""

    phi_deg: float
    phi_dot: float  # rad/s
    rate_left: float  # rad/s, encoder
    rate_right: float  # rad/s, encoder
    c_x: float = 0.0
    D: float = 15.0
    visible: bool = False


class EpisodeTask(Protocol):
    """A task's controller and reward as the bridge runs them, one tick at a time."""

    @property
    def task_id(self) -> str: ...

    @property
    def uses_camera(self) -> bool: ...

    def reset(self) -> None:
        """Start an episode: the controller's internal state (the CPG) from scratch."""
        ...

    def act(self, obs: Observation, dt: float) -> tuple[float, float]:
        """(u_L, u_R), the wheels' PWM commands."""
        ...

    def reward(self, obs: Observation) -> float: ...


class StandingTask:
    """The standing-up task (``balancer-hw``): Figure 6's controller with θ = [k_φ, k_φ̇, k_ϑ̇,
    ω, β], φ_s = 20°, the same command to both wheels, the binary upright reward."""

    task_id = STANDING_TASK_ID
    uses_camera = False

    def __init__(self, theta: tuple[float, ...] | list[float]) -> None:
        if len(theta) != len(STANDING_PARAMS):
            raise ValueError(
                f"{STANDING_TASK_ID} takes θ = [{', '.join(STANDING_PARAMS)}], got {len(theta)}"
            )
        self.thetas = np.asarray(theta, dtype=np.float64)[None, :]
        self.policy = BalancerHardwarePolicy()
        self.internal = self.policy.initial_internal(self.thetas)

    def reset(self) -> None:
        self.internal = self.policy.initial_internal(self.thetas)

    def act(self, obs: Observation, dt: float) -> tuple[float, float]:
        x = np.array([[obs.phi_deg, obs.phi_dot, obs.rate_left, obs.rate_right]])
        u, self.internal = self.policy.act(self.thetas, x, self.internal, dt)
        value = float(u[0, 0])
        return value, value

    def reward(self, obs: Observation) -> float:
        return float(upright_reward(np.array([obs.phi_deg]), np.array([obs.phi_dot]))[0])


class ApproachingTask:
    """The vision-based approach (``approach``): the simulated task's controller and reward.

    θ = [k_phi_L, k_phi_dot_L, k_phi_ddot_L, k_phi_R, …, omega, beta] (14 entries,
    agent/tasks/approach.py). Each tick's observation [φ (deg), φ̇, e_L, e_R, c_x, D] goes to
    :class:`~agent.tasks.approach.ApproachPolicy` (Figure 6's switch, one gain row per wheel,
    the third gain on the encoders' sum e_L + e_R, docs/approach-task.md §3), which returns a
    command per wheel; the reward is :func:`~agent.tasks.approach.approach_reward` of the
    robot's own readings, 0 while the target is not seen.
    """

    task_id = APPROACH_TASK_ID
    uses_camera = True

    def __init__(
        self, theta: tuple[float, ...] | list[float], reward_params: RewardParams | None = None
    ) -> None:
        if len(theta) != len(APPROACH_PARAMS):
            raise ValueError(
                f"{APPROACH_TASK_ID} takes θ = [{', '.join(APPROACH_PARAMS)}], got {len(theta)}"
            )
        self.thetas = np.asarray(theta, dtype=np.float64)[None, :]
        self.policy = ApproachPolicy()
        self.reward_params = reward_params or RewardParams()
        self.internal = self.policy.initial_internal(self.thetas)

    def reset(self) -> None:
        self.internal = self.policy.initial_internal(self.thetas)

    def act(self, obs: Observation, dt: float) -> tuple[float, float]:
        x = np.array([[obs.phi_deg, obs.phi_dot, obs.rate_left, obs.rate_right, obs.c_x, obs.D]])
        u, self.internal = self.policy.act(self.thetas, x, self.internal, dt)
        return float(u[0, 0]), float(u[0, 1])

    def reward(self, obs: Observation) -> float:
        r = approach_reward(
            np.array([obs.phi_deg]),
            np.array([obs.c_x]),
            np.array([obs.D]),
            np.array([obs.visible]),
            self.reward_params,
        )
        return float(r[0])


class Imu(Protocol):
    def reading(self) -> ImuReading: ...


class Board(Protocol):
    def reading(self) -> EncoderReading: ...

    def drive(self, u_left: float, u_right: float) -> None: ...

    def stop_motors(self) -> None: ...

    def zero(self) -> None: ...


class Camera(Protocol):
    def reading(self) -> CameraReading: ...

    def reset(self) -> int:
        """Restart the tracker before the next frame; the number its readings will carry."""
        ...


@dataclass
class Rig:
    """The robot's parts as the episode uses them."""

    imu: Imu
    board: Board
    camera: Camera | None = None


@dataclass(frozen=True)
class EpisodeSettings:
    seconds: float = EPISODE_SECONDS
    dt: float = DT
    trajectory_rows: int = TRAJECTORY_ROWS
    telemetry_hz: float = 30.0
    spin: float = 0.0002
    limits: SafetyLimits = field(default_factory=SafetyLimits)

    @property
    def steps(self) -> int:
        return max(1, round(self.seconds / self.dt))

    @property
    def decimate(self) -> int:
        return max(1, math.ceil(self.steps / self.trajectory_rows))


@dataclass(frozen=True)
class EpisodeResult:
    """An episode's return, why it ended early (None: it ran its full length), and whether it
    counts (ran to the end or stopped as the task defines: its return goes to the learner)."""

    ret: float
    steps: int
    stop_reason: str | None
    counted: bool
    metrics: dict[str, Any]
    trajectory: Trajectory


def sensors_fresh(rig: Rig, limits: SafetyLimits, now: float) -> str | None:
    """None when every sensor the episode needs is fresh, else which one is not."""
    imu, enc = rig.imu.reading(), rig.board.reading()
    if not imu.valid or now - imu.received > limits.stale_imu:
        return "imu"
    if not enc.valid or now - enc.received > limits.stale_encoder:
        return "encoder"
    if rig.camera is not None and now - rig.camera.reading().received > limits.stale_camera:
        return "camera"
    return None


def run_episode(
    task: EpisodeTask,
    rig: Rig,
    settings: EpisodeSettings | None = None,
    *,
    interrupted: Callable[[], bool] = lambda: False,
    telemetry: Callable[[dict[str, float], float], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    meta: dict[str, Any] | None = None,
) -> EpisodeResult:
    """Run one episode on ``rig``; the motors are stopped when it returns, however it ends.

    ``meta`` (e.g. the start position) goes into the episode's metrics and its trajectory's
    meta.
    """
    s = settings or EpisodeSettings()
    camera = rig.camera if task.uses_camera else None
    if task.uses_camera and camera is None:
        raise ValueError(f"task {task.task_id!r} needs a camera")
    fields = FIELDS + (CAMERA_FIELDS if camera is not None else ())
    task.reset()
    rig.board.zero()
    if camera is not None:
        _first_frame(camera, s.limits.stale_camera, clock, sleep)
    ticker = Ticker(s.dt, spin=s.spin, clock=clock, sleep=sleep)
    safety = SafetyState()
    ret = 0.0
    last_reward = 0.0
    steps = 0
    missed_total = 0
    stop_reason: str | None = None
    woke: list[float] = []
    compute: list[float] = []
    times: list[float] = []
    rows: list[tuple[float, ...]] = []
    frames = _FrameLog()
    next_row = 0
    telemetry_period = 1.0 / s.telemetry_hz if s.telemetry_hz > 0 else math.inf
    next_pose = -math.inf
    phi0: float | None = None
    imu0 = rig.imu.reading()
    enc0 = rig.board.reading()
    stop_latency = math.nan
    stop_ages: dict[str, float] = {}
    # A full garbage collection can take milliseconds; the loop makes no reference cycles, so
    # the collector waits until the episode is over.
    gc_was_enabled = gc.isenabled()
    gc.disable()
    restore_priority = raise_to_loop_priority()
    ticker.start()
    try:
        while True:
            tick = ticker.wait()
            if tick.index >= s.steps:
                # The episode's last ticks were missed: no tick runs in their place, so they
                # take the reward of the last one that ran.
                skipped = max(0, s.steps - (tick.index - tick.missed))
                missed_total += skipped
                ret += last_reward * skipped
                break
            missed_total += tick.missed
            imu = rig.imu.reading()
            enc = rig.board.reading()
            cam = camera.reading() if camera is not None else None
            safety, stop_reason = check(
                safety,
                SafetyInputs(
                    now=tick.woke,
                    imu_received=imu.received if imu.valid else -math.inf,
                    encoder_received=enc.received if enc.valid else -math.inf,
                    phi_deg=imu.phi_deg,
                    missed=tick.missed,
                    camera_received=None if cam is None else cam.received,
                    visible=False if cam is None else cam.visible,
                    D=None if cam is None else cam.D,
                    interrupted=interrupted(),
                ),
                s.limits,
            )
            if stop_reason is not None:
                rig.board.stop_motors()
                stop_latency = clock() - tick.woke
                stop_ages = {
                    "imu_age_ms": (tick.woke - imu.received) * 1e3,
                    "encoder_age_ms": (tick.woke - enc.received) * 1e3,
                    "stop_tick": tick.index,
                }
                if cam is not None:
                    stop_ages["camera_age_ms"] = (tick.woke - cam.received) * 1e3
                    stop_ages["camera_D"] = cam.D
                    stop_ages["camera_visible"] = float(cam.visible)
                break
            if cam is not None:
                frames.see(cam, tick.woke)
            obs = Observation(
                phi_deg=imu.phi_deg,
                phi_dot=imu.phi_dot,
                rate_left=enc.rate_left,
                rate_right=enc.rate_right,
                c_x=0.0 if cam is None else cam.c_x,
                D=15.0 if cam is None else cam.D,
                visible=False if cam is None else cam.visible,
            )
            u_left, u_right = task.act(obs, s.dt)
            rig.board.drive(u_left, u_right)
            r = task.reward(obs)
            ret += r * (1 + tick.missed)
            last_reward = r
            steps += 1
            woke.append(tick.woke)
            phi = math.radians(obs.phi_deg)
            if phi0 is None:
                phi0 = phi
            vartheta = (phi - phi0) - 0.5 * (enc.angle_left + enc.angle_right)
            if tick.index >= next_row:
                next_row = (tick.index // s.decimate + 1) * s.decimate
                row: tuple[float, ...] = (
                    phi,
                    obs.phi_dot,
                    vartheta,
                    obs.rate_left,
                    obs.rate_right,
                    0.5 * (u_left + u_right),
                    u_left,
                    u_right,
                    r,
                )
                if cam is not None:
                    row = (*row, obs.c_x, obs.D, float(obs.visible))
                times.append(round(tick.index * s.dt, 6))
                rows.append(tuple(_finite(v) for v in row))
            if telemetry is not None and tick.woke >= next_pose:
                next_pose = tick.woke + telemetry_period
                pose = {"phi": phi, "phi_dot": obs.phi_dot, "vartheta": vartheta, "u": u_left}
                if cam is not None:
                    pose.update(c_x=obs.c_x, D=obs.D)
                telemetry(pose, tick.index * s.dt)
            compute.append(clock() - tick.woke)
    finally:
        rig.board.stop_motors()
        restore_priority()
        if gc_was_enabled:
            gc.enable()
    imu1, enc1 = rig.imu.reading(), rig.board.reading()
    counted = stop_reason is None or stop_reason in TASK_STOPS
    c = np.asarray(compute) * 1e3
    metrics: dict[str, Any] = {
        "steps": steps,
        "seconds": round(steps * s.dt, 3),
        "stop_reason": stop_reason,
        "safety_stops": 0 if stop_reason is None else 1,
        "stop_latency_ms": None if math.isnan(stop_latency) else stop_latency * 1e3,
        **{k: (v if math.isfinite(v) else None) for k, v in stop_ages.items()},
        **loop_stats(woke, s.dt, missed_total),
        "compute_p50_ms": float(np.percentile(c, 50)) if c.size else None,
        "compute_p99_ms": float(np.percentile(c, 99)) if c.size else None,
        "imu_events": imu1.gyro_events - imu0.gyro_events,
        "encoder_reports": enc1.reports - enc0.reports,
        **(frames.stats() if camera is not None else {}),
        **(meta or {}),
    }
    trajectory = Trajectory(
        task=task.task_id,
        dt=s.dt * s.decimate,
        fields=fields,
        t=tuple(times),
        rows=tuple(rows),
        meta={
            "return": ret,
            "steps": steps,
            "stop_reason": stop_reason,
            "robot": True,
            **(meta or {}),
        },
    )
    return EpisodeResult(ret, steps, stop_reason, counted, metrics, trajectory)


def _first_frame(
    camera: Camera, timeout: float, clock: Callable[[], float], sleep: Callable[[float], None]
) -> None:
    """Restart the camera's tracker and wait (up to ``timeout``) for a frame measured after."""
    generation = camera.reset()
    deadline = clock() + timeout
    while camera.reading().resets < generation and clock() < deadline:
        sleep(0.001)


class _FrameLog:
    """What the loop saw of the camera: each new frame's arrival and detection time, and the age
    of the frame every tick acted on (the hold plus the frame's latency to the bridge)."""

    def __init__(self) -> None:
        self.count = 0
        self.last = -1
        self.received: list[float] = []
        self.detect_ms: list[float] = []
        self.age: list[float] = []
        self.visible = 0

    def see(self, cam: CameraReading, now: float) -> None:
        if cam.frames != self.last:
            if self.last >= 0:
                self.count += cam.frames - self.last
            self.last = cam.frames
            self.received.append(cam.received)
            self.detect_ms.append(cam.detect_ms)
        self.age.append(now - cam.received)
        self.visible += cam.visible

    def stats(self) -> dict[str, Any]:
        """Frames measured during the episode, their intervals, detection time and age (ms),
        and the fraction of ticks that saw the target."""

        def pct(values: list[float] | np.ndarray, p: float) -> float | None:
            a = np.asarray(values, dtype=np.float64)
            a = a[np.isfinite(a)]
            return float(np.percentile(a, p)) if a.size else None

        intervals = np.diff(np.asarray(self.received)) * 1e3
        ages = np.asarray(self.age) * 1e3
        return {
            "camera_frames": self.count,
            "camera_interval_p50_ms": pct(intervals, 50),
            "camera_interval_p99_ms": pct(intervals, 99),
            "camera_age_p50_ms": pct(ages, 50),
            "camera_age_p99_ms": pct(ages, 99),
            "detect_p50_ms": pct(self.detect_ms, 50),
            "detect_p99_ms": pct(self.detect_ms, 99),
            "visible_fraction": self.visible / len(self.age) if self.age else 0.0,
        }


def _finite(v: float) -> float:
    return float(v) if math.isfinite(v) else 0.0
