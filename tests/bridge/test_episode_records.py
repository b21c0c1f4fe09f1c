"""What an episode writes down: each wheel's command, the values a task without a camera sees,
the trajectory's rows around a missed tick, the telemetry's times and camera keys, a
non-finite sensor value, and the ages a stop reports."""

from __future__ import annotations

import gc
import math
from dataclasses import dataclass, field, replace

import numpy as np
import pytest

from agent.bridge.controllers import ApproachingTask, Observation
from agent.bridge.episode import FIELDS, EpisodeSettings, run_episode
from agent.bridge.imu import ImuReading
from agent.bridge.motor_board import EncoderReading
from agent.bridge.rig import Rig
from agent.tasks.approach import HAND_THETA
from tests.bridge.test_approach_episode import FRAME, FakeCamera
from tests.bridge.test_approach_episode import rig as camera_rig
from tests.bridge.test_episode import DT, Clock, FakeBoard, FakeImu, run

U_LEFT, U_RIGHT = 0.3, -0.7


@dataclass
class RecordingTask:
    """A task without a camera that drives the wheels apart and remembers what it saw."""

    task_id: str = "balancer-hw"
    uses_camera: bool = False
    seen: list[Observation] = field(default_factory=list)

    def reset(self) -> None:
        self.seen.clear()

    def act(self, obs: Observation, dt: float) -> tuple[float, float]:
        self.seen.append(obs)
        return U_LEFT, U_RIGHT

    def reward(self, obs: Observation) -> float:
        return 1.0


@dataclass
class OverflowingBoard(FakeBoard):
    """An encoder whose left angle has overflowed to infinity (its rates stay plausible)."""

    def reading(self) -> EncoderReading:
        return replace(super().reading(), angle_left=math.inf)


def test_a_task_without_a_camera_sees_the_defaults_and_records_no_camera_columns() -> None:
    clock = Clock()
    task = RecordingTask()
    cam = FakeCamera(clock, lambda ft: (0.3, 4.0, True))
    r = Rig(imu=FakeImu(clock), board=FakeBoard(clock), camera=cam)  # type: ignore[arg-type]
    res = run_episode(task, r, EpisodeSettings(seconds=0.5), clock=clock, sleep=clock.sleep)
    assert res.stop_reason is None and res.steps == 100
    # the rig's camera is not the task's: never reset, never read into the observation
    assert cam.resets_at == []
    assert set(task.seen) == {Observation(2.0, 0.1, 0.5, 0.5, c_x=0.0, D=15.0, visible=False)}
    assert res.trajectory.fields == FIELDS
    assert "camera_frames" not in res.metrics and "visible_fraction" not in res.metrics


def test_each_wheel_is_recorded_and_a_non_finite_value_is_written_as_0() -> None:
    clock = Clock()
    r = Rig(imu=FakeImu(clock), board=OverflowingBoard(clock))  # type: ignore[arg-type]
    res = run_episode(
        RecordingTask(), r, EpisodeSettings(seconds=0.1), clock=clock, sleep=clock.sleep
    )
    assert res.steps == 20
    col = {name: i for i, name in enumerate(FIELDS)}
    for row in res.trajectory.rows:
        assert row[col["u"]] == pytest.approx(0.5 * (U_LEFT + U_RIGHT))
        assert (row[col["u_L"]], row[col["u_R"]]) == (U_LEFT, U_RIGHT)
        assert row[col["vartheta"]] == 0.0  # φ − ½(∞ + θ_R) is not finite
    assert res.trajectory.to_json()["rows"]  # and the trajectory can be sent as JSON


def _tick_index(t: float) -> int:
    return round((t - 100.0) / DT)


def test_after_a_missed_tick_the_rows_come_back_to_the_decimation_grid() -> None:
    clock = Clock()
    # 12 ms hiccups on some sleeps: each skips two ticks, some of them the first of a window
    clock.jumps = {n: 0.012 for n in (30, 61, 92, 123)}
    board = FakeBoard(clock)
    r = Rig(imu=FakeImu(clock), board=board)  # type: ignore[arg-type]
    settings = EpisodeSettings(seconds=1.0, trajectory_rows=50)  # 200 ticks: a row in 4
    res = run_episode(RecordingTask(), r, settings, clock=clock, sleep=clock.sleep)
    ran = [_tick_index(t) for t, _, _ in board.drives]
    assert len(ran) < 200 and any(k % 4 == 0 for k in set(range(200)) - set(ran))
    # one row per window of 4 ticks: the first tick of the window that ran
    first: dict[int, int] = {}
    for k in ran:
        first.setdefault(k // 4, k)
    assert res.trajectory.t == tuple(pytest.approx(k * DT) for k in sorted(first.values()))


def test_the_telemetry_pose_carries_the_ticks_time_and_the_cameras_reading() -> None:
    clock = Clock()
    r, _, _ = camera_rig(clock, lambda ft: (0.25, 4.0, True))
    poses: list[tuple[dict[str, float], float]] = []
    run_episode(
        ApproachingTask(list(HAND_THETA)),
        r,
        EpisodeSettings(seconds=0.5),
        clock=clock,
        sleep=clock.sleep,
        telemetry=lambda p, t: poses.append((p, t)),
    )
    assert 13 <= len(poses) <= 17  # about 30 Hz over 0.5 s
    times = [t for _, t in poses]
    assert times[0] == 0.0 and times == sorted(times) and times[-1] < 0.5
    # each time is its tick's k·dt
    assert all(t == pytest.approx(round(t / DT) * DT, abs=1e-12) for t in times)
    assert times[1] == pytest.approx(7 * DT)  # the first tick at least 1/30 s after the first
    assert all((p["c_x"], p["D"]) == (0.25, 4.0) for p, _ in poses)


def test_the_first_frame_after_the_reset_starts_the_episode_at_once() -> None:
    clock = Clock()
    r, board, cam = camera_rig(clock, lambda ft: (0.0, 5.0, True))
    run_episode(
        ApproachingTask(list(HAND_THETA)),
        r,
        EpisodeSettings(seconds=0.1),
        clock=clock,
        sleep=clock.sleep,
    )
    # the next frame comes within one camera period; the wait ends with it, not at its limit
    assert board.drives[0][0] - cam.resets_at[0] <= FRAME + DT


@dataclass
class LateFaultImu(FakeImu):
    """An implausible event measured at ``fault_received`` (absolute) but first reported with
    the reading of ``fault_at`` (episode time): a fault that reached the bridge late."""

    fault_at: float = math.inf
    fault_received: float = math.inf

    def reading(self) -> ImuReading:
        r = super().reading()
        if self.clock.t - self.start < self.fault_at:
            return r
        return replace(r, faults=1, fault="gyro jump", fault_received=self.fault_received)


def test_a_late_fault_counts_the_ticks_that_ran_after_its_value_came() -> None:
    clock = Clock()
    # measured between ticks 18 and 19, reported between ticks 20 and 21
    imu = LateFaultImu(clock, fault_at=0.1003, fault_received=100.0925)
    res = run(clock, Rig(imu=imu, board=FakeBoard(clock)), seconds=1.0)  # type: ignore[arg-type]
    m = res.metrics  # type: ignore[attr-defined]
    assert m["stop_reason"] == "imu-implausible" and m["stop_tick"] == 21
    assert m["ticks_after_fault"] == 2  # ticks 19 and 20 ran on it
    assert m["fault_age_ms"] == pytest.approx((21 * DT - 0.0925) * 1e3, abs=0.003)


def test_a_silent_cameras_age_at_the_stop_is_in_ms() -> None:
    clock = Clock()
    r, board, cam = camera_rig(clock, lambda ft: (0.1, 4.0, True), silent_after=100.3)
    res = run_episode(
        ApproachingTask(list(HAND_THETA)), r, EpisodeSettings(seconds=1.0), clock=clock,
        sleep=clock.sleep,
    )  # fmt: skip
    assert res.stop_reason == "camera-stale"
    last = cam.frame_time(math.floor((100.3 - cam.first) / FRAME))
    # the stopping tick woke microseconds before the motors were stopped
    assert res.metrics["camera_age_ms"] == pytest.approx((board.stops[0] - last) * 1e3, abs=0.01)


def test_the_trajectorys_dt_is_one_row_apart() -> None:
    clock = Clock()
    r = Rig(imu=FakeImu(clock), board=FakeBoard(clock))  # type: ignore[arg-type]
    settings = EpisodeSettings(seconds=1.0, trajectory_rows=50)
    res = run_episode(RecordingTask(), r, settings, clock=clock, sleep=clock.sleep)
    assert res.trajectory.dt == pytest.approx(4 * DT, rel=1e-12)


@dataclass
class SlowTask(RecordingTask):
    """Tick k computes for k·10 µs on the simulated clock (k = 0, 1, …, 99, 0, …)."""

    clock: Clock = field(default_factory=Clock)

    def act(self, obs: Observation, dt: float) -> tuple[float, float]:
        self.clock.t += 1e-5 * (len(self.seen) % 100)
        return super().act(obs, dt)


def test_the_compute_percentiles_are_the_50th_and_the_99th() -> None:
    clock = Clock()
    r = Rig(imu=FakeImu(clock), board=FakeBoard(clock))  # type: ignore[arg-type]
    res = run_episode(
        SlowTask(clock=clock), r, EpisodeSettings(seconds=0.5), clock=clock, sleep=clock.sleep
    )
    m = res.metrics
    assert res.steps == 100
    # every tick adds the same 1 µs of clock readings: it cancels in the difference
    spent = np.arange(100) * 1e-2  # ms
    expect = np.percentile(spent, 99) - np.percentile(spent, 50)
    assert m["compute_p99_ms"] - m["compute_p50_ms"] == pytest.approx(expect, abs=1e-6)


def test_telemetry_at_half_a_hertz_is_offered_every_two_seconds_and_at_0_once() -> None:
    for hz, count in ((0.5, 3), (0.0, 1)):
        clock = Clock()
        r = Rig(imu=FakeImu(clock), board=FakeBoard(clock))  # type: ignore[arg-type]
        times: list[float] = []

        def offer(pose: dict[str, float], t: float, times: list[float] = times) -> None:
            times.append(t)

        run_episode(
            RecordingTask(), r, EpisodeSettings(seconds=4.5, telemetry_hz=hz), clock=clock,
            sleep=clock.sleep, telemetry=offer,
        )  # fmt: skip
        assert len(times) == count, hz
        assert times[0] == 0.0


class SpinClock(Clock):
    """Remembers when each sleep ended."""

    def __init__(self) -> None:
        super().__init__()
        self.woke: list[float] = []

    def sleep(self, d: float) -> None:
        super().sleep(d)
        self.woke.append(self.t)


def test_the_settings_spin_is_the_tickers() -> None:
    clock = SpinClock()
    board = FakeBoard(clock)
    r = Rig(imu=FakeImu(clock), board=board)  # type: ignore[arg-type]
    settings = EpisodeSettings(seconds=0.1, spin=0.001)
    run_episode(RecordingTask(), r, settings, clock=clock, sleep=clock.sleep)
    # each tick's sleep ends 1 ms before its deadline; the rest is spun
    for slept, (t, _, _) in zip(clock.woke, board.drives[1:], strict=False):
        assert t - slept == pytest.approx(0.001, abs=2e-5)


@dataclass
class GcTask(RecordingTask):
    """Remembers, at each tick, whether the garbage collector was on."""

    collecting: list[bool] = field(default_factory=list)

    def act(self, obs: Observation, dt: float) -> tuple[float, float]:
        self.collecting.append(gc.isenabled())
        return super().act(obs, dt)


def test_the_collector_is_off_during_the_episode_and_back_on_after() -> None:
    assert gc.isenabled()
    clock = Clock()
    r = Rig(imu=FakeImu(clock), board=FakeBoard(clock))  # type: ignore[arg-type]
    task = GcTask()
    run_episode(task, r, EpisodeSettings(seconds=0.05), clock=clock, sleep=clock.sleep)
    assert task.collecting == [False] * 10
    assert gc.isenabled()


def test_a_camera_task_on_a_rig_without_one_is_refused_by_name() -> None:
    clock = Clock()
    r = Rig(imu=FakeImu(clock), board=FakeBoard(clock))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="task 'approach' needs a camera"):
        run_episode(ApproachingTask(list(HAND_THETA)), r, clock=clock, sleep=clock.sleep)


def test_a_camera_reading_no_detector_makes_stops_the_motors() -> None:
    clock = Clock()
    r, board, _ = camera_rig(clock, lambda ft: (math.nan if ft > 100.2 else 0.1, 4.0, True))
    res = run_episode(
        ApproachingTask(list(HAND_THETA)), r, EpisodeSettings(seconds=1.0), clock=clock,
        sleep=clock.sleep,
    )  # fmt: skip
    assert res.stop_reason == "camera-implausible" and not res.counted
    assert 0.2 < board.stops[0] - 100.0 < 0.2 + FRAME + DT


@dataclass
class OldFaultBoard(FakeBoard):
    """A board that counted a fault before this episode began."""

    def reading(self) -> EncoderReading:
        return replace(super().reading(), faults=1, fault="rate jump", fault_received=90.0)


def test_a_fault_from_before_the_episode_does_not_stop_it() -> None:
    clock = Clock()
    res = run(clock, Rig(imu=FakeImu(clock), board=OldFaultBoard(clock)), seconds=0.2)  # type: ignore[arg-type]
    assert res.stop_reason is None and res.steps == 40  # type: ignore[attr-defined]


@dataclass
class NeverImu(FakeImu):
    """A filter that has had no event: no time, and values that are not numbers."""

    def reading(self) -> ImuReading:
        r = super().reading()
        return replace(r, phi_deg=math.nan, phi_dot=math.nan, received=-math.inf, valid=False)


def test_an_imu_that_never_reported_is_stale_and_its_age_is_none() -> None:
    clock = Clock()
    res = run(clock, Rig(imu=NeverImu(clock), board=FakeBoard(clock)), seconds=0.2)  # type: ignore[arg-type]
    m = res.metrics  # type: ignore[attr-defined]
    # not yet valid: silent, whatever its values say
    assert m["stop_reason"] == "imu-stale" and m["imu_age_ms"] is None
    assert m["encoder_age_ms"] is not None


def test_an_absurd_fused_rate_stops_the_motors() -> None:
    clock = Clock()
    res = run(clock, Rig(imu=FakeImu(clock, phi_dot=1e4), board=FakeBoard(clock)), seconds=0.2)  # type: ignore[arg-type]
    assert res.stop_reason == "imu-implausible" and res.steps == 0  # type: ignore[attr-defined]
