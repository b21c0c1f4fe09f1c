"""What an episode reports about itself, in its units: counts over the episode (not since the
sensors started), times in milliseconds, and a fault's age and the ticks that ran after it."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import pytest

from agent.bridge.controllers import StandingTask
from agent.bridge.episode import EpisodeSettings, run_episode
from agent.bridge.imu import ImuReading
from agent.bridge.motor_board import EncoderReading
from agent.bridge.rig import Rig
from agent.tasks.balancer_hw import PAPER_THETA
from tests.bridge.test_episode import DT, Clock, FakeBoard, FakeImu, run


@dataclass
class CountingBoard(FakeBoard):
    """One report every 2 ms since t = 90 (long before the episode)."""

    def reading(self) -> EncoderReading:
        return replace(super().reading(), reports=int((self.clock.t - 90.0) / 0.002))


@dataclass
class FaultyImu(FakeImu):
    """An implausible event at ``fault_at`` (episode time), counted from then on."""

    fault_at: float = math.inf

    def reading(self) -> ImuReading:
        r = super().reading()
        if self.clock.t - self.start < self.fault_at:
            return r
        return replace(r, faults=1, fault="gyro jump", fault_received=self.start + self.fault_at)


def test_a_full_episode_counts_its_own_events_and_times_in_ms() -> None:
    clock = Clock()
    # the IMU has counted events since t = 99, the board reports since t = 90
    imu = FakeImu(clock, start=99.0)
    r = Rig(imu=imu, board=CountingBoard(clock))  # type: ignore[arg-type]
    res = run(clock, r, seconds=0.5)
    m = res.metrics  # type: ignore[attr-defined]
    assert (m["steps"], m["seconds"], m["stop_reason"], m["safety_stops"]) == (100, 0.5, None, 0)
    assert m["stop_latency_ms"] is None  # nothing stopped it
    assert m["imu_events"] == 100  # 0.5 s of 200 Hz events: those of the episode only
    assert m["encoder_reports"] == pytest.approx(250, abs=1)  # 0.5 s at one per 2 ms
    # every reading of the simulated clock costs 1 µs: a tick computes in about 1 µs
    assert m["compute_p50_ms"] == pytest.approx(1e-3, rel=1e-4)
    assert m["compute_p99_ms"] == pytest.approx(1e-3, rel=1e-4)
    assert "imu_age_ms" not in m and "fault" not in m


def test_a_fault_stops_the_next_tick_and_says_how_old_it_was() -> None:
    clock = Clock()
    imu = FaultyImu(clock, fault_at=0.1003)  # between ticks 20 and 21
    r = Rig(imu=imu, board=FakeBoard(clock))  # type: ignore[arg-type]
    res = run(clock, r, seconds=1.0)
    m = res.metrics  # type: ignore[attr-defined]
    assert m["stop_reason"] == "imu-implausible" and m["fault"] == "gyro jump"
    assert m["stop_tick"] == res.steps == 21  # type: ignore[attr-defined]
    # tick 21 wakes at 0.105 s (0.2 ms early, then spins to it): the fault is 4.7 ms old
    assert m["fault_age_ms"] == pytest.approx((21 * DT - 0.1003) * 1e3, abs=0.003)
    assert m["ticks_after_fault"] == 0  # the first tick that could see it stopped
    assert m["stop_latency_ms"] == pytest.approx(1e-3, rel=1e-4)


@dataclass
class FaultyBoard(FakeBoard):
    """An implausible report at t = 100.1, counted from then on."""

    def reading(self) -> EncoderReading:
        r = super().reading()
        if self.clock.t < 100.1:
            return r
        return replace(r, faults=1, fault="rate jump", fault_received=100.1)


def test_an_encoder_fault_is_recorded_and_a_stale_sensor_records_none() -> None:
    clock = Clock()
    res = run(clock, Rig(imu=FakeImu(clock), board=FaultyBoard(clock)), seconds=1.0)  # type: ignore[arg-type]
    m = res.metrics  # type: ignore[attr-defined]
    assert m["stop_reason"] == "encoder-implausible" and m["fault"] == "rate jump"
    clock = Clock()
    res = run(clock, Rig(imu=FakeImu(clock, silent_after=0.1), board=FakeBoard(clock)), seconds=1.0)  # type: ignore[arg-type]
    m = res.metrics  # type: ignore[attr-defined]
    assert m["stop_reason"] == "imu-stale"
    assert not {"fault", "fault_age_ms", "ticks_after_fault"} & set(m)


def test_the_trajectory_keeps_one_row_in_decimate() -> None:
    clock = Clock()
    r = Rig(imu=FakeImu(clock), board=FakeBoard(clock))  # type: ignore[arg-type]
    settings = EpisodeSettings(seconds=1.0, trajectory_rows=50)  # 200 ticks: every 4th
    res = run_episode(StandingTask(list(PAPER_THETA)), r, settings, clock=clock, sleep=clock.sleep)
    traj = res.trajectory.to_json()
    assert settings.decimate == 4
    assert traj["t"] == [pytest.approx(k * DT) for k in range(0, 200, 4)]


def test_ticks_missed_mid_episode_and_at_its_end_are_all_counted() -> None:
    clock = Clock()
    clock.jumps = {50: 0.012, 399: 0.012}  # a hiccup, then the last tick past the end
    res = run(clock, Rig(imu=FakeImu(clock), board=FakeBoard(clock)), seconds=2.0)  # type: ignore[arg-type]
    m = res.metrics  # type: ignore[attr-defined]
    assert res.steps + m["missed_deadlines"] == 400  # type: ignore[attr-defined]
    assert res.ret == 400.0  # type: ignore[attr-defined]
