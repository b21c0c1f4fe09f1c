"""A loop that wakes past the episode's end after a stall: the ticks it skipped inside the
episode ran no check, so that wake-up runs the missed-deadlines check for them and stops the
motors there, instead of reporting an episode run to its end (and, if no tick ran at all, a
return of 0 that would count)."""

from __future__ import annotations

from agent.bridge.rig import Rig
from agent.bridge.safety import SafetyLimits
from tests.bridge.test_episode import DT, Clock, FakeBoard, FakeImu, run

LIMIT = SafetyLimits().max_consecutive_misses


class StallingClock(Clock):
    """A clock whose ``stall_read``-th reading comes ``stall`` seconds after the one before."""

    def __init__(self, stall_read: int, stall: float) -> None:
        super().__init__()
        self.reads = 0
        self.stall_read, self.stall = stall_read, stall

    def __call__(self) -> float:
        self.reads += 1
        if self.reads == self.stall_read:
            self.t += self.stall
        return super().__call__()


def test_a_first_wake_up_past_the_end_stops_on_missed_deadlines_with_no_tick_run() -> None:
    # reading 1 is the ticker's start (t0), reading 2 the first wait's: the whole 2 s episode
    # (400 ticks) passes between them
    clock = StallingClock(stall_read=2, stall=3.0)
    board = FakeBoard(clock)
    res = run(clock, Rig(imu=FakeImu(clock), board=board), seconds=2.0)  # type: ignore[arg-type]
    assert res.steps == 0 and board.drives == []  # type: ignore[attr-defined]
    assert res.stop_reason == "missed-deadlines" and not res.counted  # type: ignore[attr-defined]
    assert res.ret == 0.0  # type: ignore[attr-defined]
    m = res.metrics  # type: ignore[attr-defined]
    assert m["missed_deadlines"] == 400 and m["safety_stops"] == 1
    # stopped at that wake-up (3 s after the start), not only in run_episode's cleanup
    assert len(board.stops) == 2 and board.stops[0] - 100.0 < 3.0 + DT
    assert m["stop_latency_ms"] is not None and m["stop_latency_ms"] < 1.0


def test_a_stall_over_the_end_that_skips_the_limit_inside_the_episode_stops() -> None:
    clock = Clock()
    # the 390th wait (tick 390 of 0–399) wakes 80 ms late: ticks 390–399 (10, the limit) are
    # skipped inside the episode, and the wake-up is past its end
    clock.jumps = {390: 0.08}
    board = FakeBoard(clock)
    res = run(clock, Rig(imu=FakeImu(clock), board=board), seconds=2.0)  # type: ignore[arg-type]
    assert res.steps == 390 and res.stop_reason == "missed-deadlines"  # type: ignore[attr-defined]
    assert not res.counted  # type: ignore[attr-defined]
    # the skipped ticks are not credited: a stopped episode's return is what ran
    assert res.ret == 390.0  # type: ignore[attr-defined]
    m = res.metrics  # type: ignore[attr-defined]
    assert m["missed_deadlines"] == LIMIT and m["stop_tick"] >= 400
    assert board.stops[0] - board.drives[-1][0] < 0.08 + 2 * DT


def test_fewer_skipped_than_the_limit_at_the_end_still_counts_and_is_credited() -> None:
    clock = Clock()
    clock.jumps = {391: 0.08}  # ticks 391–399: 9 skipped inside the episode
    board = FakeBoard(clock)
    res = run(clock, Rig(imu=FakeImu(clock), board=board), seconds=2.0)  # type: ignore[arg-type]
    assert res.stop_reason is None and res.counted  # type: ignore[attr-defined]
    assert res.steps == 391 and res.metrics["missed_deadlines"] == LIMIT - 1  # type: ignore[attr-defined]
    assert res.ret == 400.0  # type: ignore[attr-defined]
    assert len(board.stops) == 1  # run_episode's own stop at the end, no safety stop


def test_one_tick_skipped_at_the_end_is_still_checked_for_a_stale_imu() -> None:
    # the IMU falls silent 1.945 s in: tick 398 (1.990 s) sees it 45 ms old, within the limit;
    # the wait for tick 399 wakes 6 ms late, so tick 399 is skipped and the wake-up (2.001 s)
    # is past the end: the IMU is then 56 ms old, and that wake-up's check stops the motors
    clock = Clock()
    clock.jumps = {399: 0.006}
    board = FakeBoard(clock)
    imu = FakeImu(clock, silent_after=1.945)
    assert 0.045 < SafetyLimits().stale_imu < 0.056
    res = run(clock, Rig(imu=imu, board=board), seconds=2.0)  # type: ignore[arg-type]
    assert res.stop_reason == "imu-stale" and not res.counted  # type: ignore[attr-defined]
    assert res.steps == 399 and res.metrics["missed_deadlines"] == 1  # type: ignore[attr-defined]
    assert res.ret == 399.0  # type: ignore[attr-defined]  # the skipped tick is not credited
