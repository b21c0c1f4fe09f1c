"""The bridge's scheduling: its threads under SCHED_FIFO below the control loop, which rises
above them for an episode and comes back after it. Needs CAP_SYS_NICE (CI runs as root)."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from typing import TypeVar

import pytest

from agent.bridge.ticker import (
    LOOP_PRIORITY,
    SENSOR_PRIORITY,
    raise_to_loop_priority,
    request_realtime,
)

T = TypeVar("T")


def _in_thread(fn: Callable[[], T]) -> T:
    """Run ``fn`` on a fresh thread: scheduling priorities are per thread, and the test's own
    thread must keep its normal one."""
    out: list[T] = []
    t = threading.Thread(target=lambda: out.append(fn()))
    t.start()
    t.join(10)
    return out[0]


def test_the_loop_rises_above_its_sensor_threads_and_returns_to_them() -> None:
    def scenario() -> tuple[int, int, int, int] | str:
        problem = request_realtime(SENSOR_PRIORITY)
        if problem is not None:
            return problem
        before = os.sched_getparam(0).sched_priority
        seen: list[int] = []
        reader = threading.Thread(target=lambda: seen.append(os.sched_getparam(0).sched_priority))
        restore = raise_to_loop_priority()
        during = os.sched_getparam(0).sched_priority
        restore()
        reader.start()  # a thread started by the bridge's thread inherits its priority
        reader.join(10)
        return before, during, os.sched_getparam(0).sched_priority, seen[0]

    outcome = _in_thread(scenario)
    if isinstance(outcome, str):
        pytest.skip(f"no real-time priority here: {outcome}")
    before, during, after, inherited = outcome
    assert (before, during, after, inherited) == (
        SENSOR_PRIORITY,
        LOOP_PRIORITY,
        SENSOR_PRIORITY,
        SENSOR_PRIORITY,
    )
    assert LOOP_PRIORITY > SENSOR_PRIORITY


def test_without_real_time_priority_the_loop_is_left_as_it_is() -> None:
    def scenario() -> tuple[int, int]:
        restore = raise_to_loop_priority()
        during = os.sched_getscheduler(0)
        restore()
        return during, os.sched_getscheduler(0)

    assert _in_thread(scenario) == (os.SCHED_OTHER, os.SCHED_OTHER)
