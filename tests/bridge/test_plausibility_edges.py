"""The plausibility checks at their edges: a value at a sensor's full scale is a reading, one
beyond is not; the rate of change is judged only over a gap short enough to tell (0 < dt ≤
0.1 s), with the allowed step exactly at its limit; a frozen stream is exactly
FROZEN_EVENTS identical events; every axis counts; and the messages say what was seen."""

from __future__ import annotations

import math

from agent.bridge.motor_board import MAX_WHEEL_RATE
from agent.bridge.plausibility import (
    ACCELEROMETER_LIMITS,
    CAMERA_D_MAX,
    FROZEN_EVENTS,
    GYRO_RANGE,
    GYROSCOPE_LIMITS,
    StreamCheck,
    StreamLimits,
    camera_fault,
    fused_fault,
    vector_fault,
)
from agent.bridge.plausibility import wheel_fault as wheel

G = 9.80665
MS = 1_000_000  # ns
#: a stream of unit range 100 that may change by 10 units a second
SLOW = StreamLimits("probe", "u", 100.0, slew=10.0)


def test_a_value_at_full_scale_is_a_reading_and_only_three_values_are_the_vector() -> None:
    assert vector_fault([GYRO_RANGE, -GYRO_RANGE, 0.0], GYROSCOPE_LIMITS) is None
    assert vector_fault([0.0, 0.0, GYRO_RANGE * 1.0001], GYROSCOPE_LIMITS) is not None
    # Android may append values (an uncalibrated sensor's bias): they are not the vector
    assert vector_fault([0.0, 0.0, 0.0, 1e10], GYROSCOPE_LIMITS) is None
    assert fused_fault(0.0, GYRO_RANGE) is None and fused_fault(0.0, -GYRO_RANGE) is None
    assert wheel(MAX_WHEEL_RATE, -MAX_WHEEL_RATE, MAX_WHEEL_RATE) is None
    assert wheel(0.0, MAX_WHEEL_RATE * 1.0001, MAX_WHEEL_RATE) is not None


def test_every_axis_is_judged_for_its_rate_of_change() -> None:
    for axis in range(3):
        check = StreamCheck(GYROSCOPE_LIMITS)
        assert check.check([0.0, 0.0, 0.0], 0) is None
        jump = [0.0, 0.0, 0.0]
        jump[axis] = 60.0  # 60 rad/s in 5 ms: 12,000 rad/s², over the 10,000
        assert check.check(jump, 5 * MS) == (
            "gyroscope jumped 60 rad/s in 5 ms (over 10000 rad/s/s)"
        ), axis


def test_the_rate_is_judged_only_over_a_gap_that_can_tell() -> None:
    # the same timestamp twice says nothing about a rate
    same = StreamCheck(SLOW)
    assert same.check([0.0, 0.0, 0.0], 7 * MS) is None
    assert same.check([50.0, 0.0, 0.0], 7 * MS) is None
    # at 0.1 s the step may be 1 unit: 5 is a jump
    at_edge = StreamCheck(SLOW)
    assert at_edge.check([0.0, 0.0, 0.0], 0) is None
    assert "jumped 5 u in 100 ms" in (at_edge.check([5.0, 0.0, 0.0], 100 * MS) or "")
    # the gap in ms, to three digits: 7 ms allows 0.07 u
    odd = StreamCheck(SLOW)
    assert odd.check([0.0, 0.0, 0.0], 0) is None
    assert odd.check([1.0, 0.0, 0.0], 7 * MS) == "probe jumped 1 u in 7 ms (over 10 u/s)"
    # beyond 0.1 s the gap is too long to tell a jump from a change
    after_gap = StreamCheck(SLOW)
    assert after_gap.check([0.0, 0.0, 0.0], 0) is None
    assert after_gap.check([50.0, 0.0, 0.0], 500 * MS) is None


def test_a_step_of_exactly_the_allowed_change_passes() -> None:
    # under 1 ms apart the allowance is that of 1 ms
    check = StreamCheck(StreamLimits("probe", "u", 100.0, slew=1000.0))
    assert check.check([0.0, 0.0, 0.0], 0) is None
    assert check.check([1.0, 0.0, 0.0], 1) is None  # 1000 u/s × 1 ms = 1 u, exactly
    assert check.check([2.0 + 1e-9, 0.0, 0.0], 2) is not None


def test_frozen_is_exactly_frozen_events_identical_ones_after_a_change() -> None:
    check = StreamCheck(ACCELEROMETER_LIMITS)
    assert check.check([0.0, G, 0.1], 0) is None
    # after a different event, FROZEN_EVENTS − 1 identical ones are still a stream
    seen = [check.check([0.0, G, 0.0], k * 5 * MS) for k in range(1, FROZEN_EVENTS)]
    assert seen == [None] * (FROZEN_EVENTS - 1)
    assert "frozen" in (check.check([0.0, G, 0.0], FROZEN_EVENTS * 5 * MS) or "")


def test_a_camera_reading_with_either_value_not_a_number_is_refused() -> None:
    assert camera_fault(math.nan, 5.0) == "camera reading not a number (c_x nan, D 5.0)"
    assert camera_fault(0.0, math.nan) is not None
    # D = 0 is a reading (the target at the lens), as D = 15 (invisible)
    assert camera_fault(0.0, 0.0) is None and camera_fault(0.0, CAMERA_D_MAX) is None
