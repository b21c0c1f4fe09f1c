"""One robot episode: the paper's 200 Hz switching controller on the real (or virtual) robot.

Each tick (dt = 5 ms, absolute deadlines, agent/bridge/ticker.py) reads the latest fused IMU
tilt, the encoder rates and, in the approach task, the camera's (c_x, D); runs the safety
checks (agent/bridge/safety.py), the plausibility of every value among them
(agent/bridge/plausibility.py), which stop the motors in that same tick; then the task's
controller and reward (agent/bridge/controllers.py, imported from the simulated tasks so that
the robot runs exactly what was learned in simulation); and sends both wheels' commands. It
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
the ticks missed are the episode's 12,000. The number of missed ticks is in the metrics. A
wake-up past the episode's end runs the checks for the ticks it skipped inside the episode, so
a stall over the end (or over the whole episode) is a missed-deadlines stop like any other.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from agent.bridge.camera_source import CameraReading
from agent.bridge.controllers import EpisodeTask, Observation
from agent.bridge.frame_log import FrameLog
from agent.bridge.imu import ImuReading
from agent.bridge.motor_board import MAX_WHEEL_RATE, EncoderReading
from agent.bridge.plausibility import camera_fault, fused_fault, wheel_fault
from agent.bridge.rig import Camera, Rig
from agent.bridge.safety import TASK_STOPS, SafetyInputs, SafetyLimits, SafetyState, check
from agent.bridge.ticker import Tick, Ticker, loop_stats, raise_to_loop_priority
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
class EpisodeSettings:
    seconds: float = EPISODE_SECONDS
    dt: float = DT
    trajectory_rows: int = TRAJECTORY_ROWS
    telemetry_hz: float = 30.0
    spin: float = 0.0002
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    max_wheel_rate: float = MAX_WHEEL_RATE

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


@dataclass(frozen=True)
class _Readings:
    """One tick's sensors, as read at its start."""

    imu: ImuReading
    enc: EncoderReading
    cam: CameraReading | None

    def observation(self) -> Observation:
        cam = self.cam
        return Observation(
            phi_deg=self.imu.phi_deg,
            phi_dot=self.imu.phi_dot,
            rate_left=self.enc.rate_left,
            rate_right=self.enc.rate_right,
            c_x=0.0 if cam is None else cam.c_x,
            D=15.0 if cam is None else cam.D,
            visible=False if cam is None else cam.visible,
        )


class _Episode:
    """The loop's state over one episode; :meth:`tick` runs one control tick."""

    def __init__(
        self,
        task: EpisodeTask,
        rig: Rig,
        s: EpisodeSettings,
        interrupted: Callable[[], bool],
        telemetry: Callable[[dict[str, float], float], None] | None,
        clock: Callable[[], float],
    ) -> None:
        self.task, self.rig, self.s = task, rig, s
        self.camera = rig.camera if task.uses_camera else None
        self.interrupted, self.telemetry, self.clock = interrupted, telemetry, clock
        self.safety = SafetyState()
        self.ret = 0.0
        self.last_reward = 0.0
        self.steps = 0
        self.missed_total = 0
        self.stop_reason: str | None = None
        self.stop_info: dict[str, Any] = {}
        self.woke: list[float] = []
        self.compute: list[float] = []
        self.times: list[float] = []
        self.rows: list[tuple[float, ...]] = []
        self.frames = FrameLog()
        self.next_row = 0
        self.telemetry_period = 1.0 / s.telemetry_hz if s.telemetry_hz > 0 else math.inf
        self.next_pose = -math.inf
        self.phi0: float | None = None
        self.imu0 = rig.imu.reading()
        self.enc0 = rig.board.reading()
        self.stop_latency = math.nan

    def end(self, tick: Tick) -> None:
        """The loop woke at or past the episode's end. The ticks it skipped inside the episode
        (its last ones, or all of them when the first wake-up is already past the end) ran no
        check, so this wake-up runs the checks for them as a tick would: enough of them in a
        row is a missed-deadlines stop, here and now. Otherwise no tick runs in their place,
        so they take the reward of the last one that ran."""
        skipped = max(0, self.s.steps - (tick.index - tick.missed))
        self.missed_total += skipped
        if skipped > 0 and self.stopped(replace(tick, missed=skipped), self.read()):
            return
        self.ret += self.last_reward * skipped

    def read(self) -> _Readings:
        return _Readings(
            self.rig.imu.reading(),
            self.rig.board.reading(),
            self.camera.reading() if self.camera is not None else None,
        )

    def stopped(self, tick: Tick, now: _Readings) -> bool:
        """Run the safety checks on what ``tick`` sees; if one fires, stop the motors now."""
        self.safety, self.stop_reason = check(self.safety, self.inputs(tick, now), self.s.limits)
        if self.stop_reason is None:
            return False
        self.rig.board.stop_motors()
        self.stop_latency = self.clock() - tick.woke
        self.stop_info = self.stop_ages(tick, now)
        return True

    def tick(self, tick: Tick) -> bool:
        """One control tick; False when the episode stops here."""
        self.missed_total += tick.missed
        now = self.read()
        if self.stopped(tick, now):
            return False
        if now.cam is not None:
            self.frames.see(now.cam, tick.woke)
        obs = now.observation()
        u_left, u_right = self.task.act(obs, self.s.dt)
        self.rig.board.drive(u_left, u_right)
        r = self.task.reward(obs)
        self.ret += r * (1 + tick.missed)
        self.last_reward = r
        self.steps += 1
        self.woke.append(tick.woke)
        self.record(tick, obs, now.enc, (u_left, u_right), r)
        self.compute.append(self.clock() - tick.woke)
        return True

    def inputs(self, tick: Tick, now: _Readings) -> SafetyInputs:
        imu, enc, cam = now.imu, now.enc, now.cam
        return SafetyInputs(
            now=tick.woke,
            imu_received=imu.received if imu.valid else -math.inf,
            encoder_received=enc.received if enc.valid else -math.inf,
            phi_deg=imu.phi_deg,
            missed=tick.missed,
            camera_received=None if cam is None else cam.received,
            visible=False if cam is None else cam.visible,
            D=None if cam is None else cam.D,
            interrupted=self.interrupted(),
            imu_fault=(imu.fault if imu.faults > self.imu0.faults else None)
            or (fused_fault(imu.phi_deg, imu.phi_dot) if imu.valid else None),
            encoder_fault=(enc.fault if enc.faults > self.enc0.faults else None)
            or (wheel_fault(enc.rate_left, enc.rate_right, self.s.max_wheel_rate)),
            camera_fault=None if cam is None else camera_fault(cam.c_x, cam.D),
        )

    def stop_ages(self, tick: Tick, now: _Readings) -> dict[str, Any]:
        """What the tick that stopped saw: its sensors' ages, and any fault's text."""
        imu, enc, cam = now.imu, now.enc, now.cam
        info: dict[str, Any] = {
            "imu_age_ms": (tick.woke - imu.received) * 1e3,
            "encoder_age_ms": (tick.woke - enc.received) * 1e3,
            "stop_tick": tick.index,
        }
        fault = None
        if imu.faults > self.imu0.faults:
            fault = (imu.fault, imu.fault_received)
        elif enc.faults > self.enc0.faults:
            fault = (enc.fault, enc.fault_received)
        if fault is not None:
            info["fault"] = fault[0]
            info["fault_age_ms"] = (tick.woke - fault[1]) * 1e3
            # ticks that ran after the bad value came and did not stop: 0 when the first tick
            # that could see it stopped (however late a loaded machine woke it)
            info["ticks_after_fault"] = sum(1 for w in self.woke if w >= fault[1])
        if cam is not None:
            info["camera_age_ms"] = (tick.woke - cam.received) * 1e3
            info["camera_D"] = cam.D
            info["camera_visible"] = float(cam.visible)
        return info

    def record(
        self,
        tick: Tick,
        obs: Observation,
        enc: EncoderReading,
        u: tuple[float, float],
        r: float,
    ) -> None:
        """The trajectory's row (decimated) and the telemetry's pose (about 30 Hz)."""
        s = self.s
        phi = math.radians(obs.phi_deg)
        if self.phi0 is None:
            self.phi0 = phi
        vartheta = (phi - self.phi0) - 0.5 * (enc.angle_left + enc.angle_right)
        if tick.index >= self.next_row:
            self.next_row = (tick.index // s.decimate + 1) * s.decimate
            row: tuple[float, ...] = (phi, obs.phi_dot, vartheta, obs.rate_left, obs.rate_right)
            row = (*row, 0.5 * (u[0] + u[1]), u[0], u[1], r)
            if self.camera is not None:
                row = (*row, obs.c_x, obs.D, float(obs.visible))
            self.times.append(round(tick.index * s.dt, 6))
            self.rows.append(tuple(_finite(v) for v in row))
        if self.telemetry is not None and tick.woke >= self.next_pose:
            self.next_pose = tick.woke + self.telemetry_period
            pose = {"phi": phi, "phi_dot": obs.phi_dot, "vartheta": vartheta, "u": u[0]}
            if self.camera is not None:
                pose.update(c_x=obs.c_x, D=obs.D)
            self.telemetry(pose, tick.index * s.dt)

    def result(self, meta: dict[str, Any]) -> EpisodeResult:
        s, stop = self.s, self.stop_reason
        imu1, enc1 = self.rig.imu.reading(), self.rig.board.reading()
        c = np.asarray(self.compute) * 1e3
        ages = {
            k: (v if not isinstance(v, float) or math.isfinite(v) else None)
            for k, v in self.stop_info.items()
        }
        metrics: dict[str, Any] = {
            "steps": self.steps,
            "seconds": round(self.steps * s.dt, 3),
            "stop_reason": stop,
            "safety_stops": 0 if stop is None else 1,
            "stop_latency_ms": None if math.isnan(self.stop_latency) else self.stop_latency * 1e3,
            **ages,
            **loop_stats(self.woke, s.dt, self.missed_total),
            "compute_p50_ms": float(np.percentile(c, 50)) if c.size else None,
            "compute_p99_ms": float(np.percentile(c, 99)) if c.size else None,
            "imu_events": imu1.gyro_events - self.imu0.gyro_events,
            "encoder_reports": enc1.reports - self.enc0.reports,
            **(self.frames.stats() if self.camera is not None else {}),
            **meta,
        }
        fields = FIELDS + (CAMERA_FIELDS if self.camera is not None else ())
        trajectory = Trajectory(
            task=self.task.task_id,
            dt=s.dt * s.decimate,
            fields=fields,
            t=tuple(self.times),
            rows=tuple(self.rows),
            meta={"return": self.ret, "steps": self.steps, "stop_reason": stop, "robot": True}
            | meta,
        )
        counted = stop is None or stop in TASK_STOPS
        return EpisodeResult(self.ret, self.steps, stop, counted, metrics, trajectory)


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
    if task.uses_camera and rig.camera is None:
        raise ValueError(f"task {task.task_id!r} needs a camera")
    task.reset()
    rig.board.zero()
    if task.uses_camera and rig.camera is not None:
        _first_frame(rig.camera, s.limits.stale_camera, clock, sleep)
    episode = _Episode(task, rig, s, interrupted, telemetry, clock)
    ticker = Ticker(s.dt, spin=s.spin, clock=clock, sleep=sleep)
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
                episode.end(tick)
                break
            if not episode.tick(tick):
                break
    finally:
        rig.board.stop_motors()
        restore_priority()
        if gc_was_enabled:
            gc.enable()
    return episode.result(meta or {})


def _first_frame(
    camera: Camera, timeout: float, clock: Callable[[], float], sleep: Callable[[float], None]
) -> None:
    """Restart the camera's tracker and wait (up to ``timeout``) for a frame measured after."""
    generation = camera.reset()
    deadline = clock() + timeout
    while camera.reading().resets < generation and clock() < deadline:
        sleep(0.001)


def _finite(v: float) -> float:
    return float(v) if math.isfinite(v) else 0.0
