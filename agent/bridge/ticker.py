"""Absolute-deadline timing for the 200 Hz control loop, and the loop's period statistics.

Tick k is due at t₀ + k·dt on the monotonic clock. The loop sleeps until shortly before the
deadline and spins the last ``spin`` seconds (0.2 ms by default: Linux wakes a sleeper some
50–100 µs late), so the period error does not accumulate and jitter stays at the spin's
resolution. A tick that wakes more than a whole period late has missed its deadline; the
schedule then skips the ticks it cannot make up (the robot needs the next command now, not a
burst of stale ones) and reports how many it skipped.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np


def schedule(k: int, t0: float, period: float, now: float) -> tuple[int, int]:
    """The tick to run at ``now`` and how many were missed, from the next due tick ``k``.

    Tick k is on time while ``now`` ≤ t₀ + (k + 1)·period; later than that, the ticks whose
    deadline plus one period has passed are skipped: the result is (k + m, m).
    """
    late = now - (t0 + k * period)
    if late <= period:
        return k, 0
    missed = math.floor(late / period)
    return k + missed, missed


@dataclass(frozen=True)
class Tick:
    index: int  # the tick number k (skipped ticks are never run)
    deadline: float  # t₀ + k·dt
    woke: float  # when the loop got control
    missed: int  # ticks skipped just before this one


class Ticker:
    def __init__(
        self,
        period: float,
        *,
        spin: float = 0.0002,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if period <= 0.0:
            raise ValueError("period must be positive")
        self.period = period
        self.spin = spin
        self.clock = clock
        self.sleep = sleep
        self.t0 = 0.0
        self.k = 0

    def start(self, t0: float | None = None) -> None:
        self.t0 = self.clock() if t0 is None else t0
        self.k = 0

    def wait(self) -> Tick:
        deadline = self.t0 + self.k * self.period
        now = self.clock()
        if now < deadline - self.spin:
            self.sleep(deadline - self.spin - now)
        now = self.clock()
        while now < deadline:
            now = self.clock()
        k, missed = schedule(self.k, self.t0, self.period, now)
        self.k = k + 1
        return Tick(index=k, deadline=self.t0 + k * self.period, woke=now, missed=missed)


def loop_stats(woke: Sequence[float], period: float, missed: int) -> dict[str, float | int]:
    """Period p50/p99/max, p99 of the period error |Δt − dt| and the lateness, in ms."""
    w = np.asarray(woke, dtype=np.float64)
    if w.size < 2:
        return {"missed_deadlines": int(missed), "ticks": int(w.size)}
    periods = np.diff(w)
    error = np.abs(periods - period)
    return {
        "ticks": int(w.size),
        "period_p50_ms": float(np.percentile(periods, 50) * 1e3),
        "period_p99_ms": float(np.percentile(periods, 99) * 1e3),
        "period_max_ms": float(periods.max() * 1e3),
        "period_error_p99_ms": float(np.percentile(error, 99) * 1e3),
        "period_error_max_ms": float(error.max() * 1e3),
        "missed_deadlines": int(missed),
    }


#: SCHED_FIFO priority of the control loop while an episode runs
LOOP_PRIORITY = 20
#: SCHED_FIFO priority of everything else the bridge runs (sensor readers, the motor board's
#: reader, the lease keeper, telemetry): below the loop, above every normal process
SENSOR_PRIORITY = 10


def request_realtime(priority: int = SENSOR_PRIORITY) -> str | None:
    """Put the calling thread under SCHED_FIFO at ``priority``; None on success, else why not.

    Linux only, and it needs CAP_SYS_NICE (root, or ``setcap cap_sys_nice+ep`` on the Python
    binary). Threads started afterwards inherit it. The bridge asks for SENSOR_PRIORITY before
    it opens the robot, so its sensor and network threads run under it too, and the loop rises
    to LOOP_PRIORITY for each episode (:func:`raise_to_loop_priority`). The threads share one
    GIL: a sensor thread at normal priority that a busy machine preempts while it holds the GIL
    can stall the loop for a whole scheduler slice.
    They all block on I/O or sleep most of the time, so none can starve the machine.
    """
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as e:
        return f"{type(e).__name__}: {e}"
    return None


def raise_to_loop_priority() -> Callable[[], None]:
    """A thread under SCHED_FIFO rises to LOOP_PRIORITY; returns what puts it back. Other
    threads are left as they are (no real-time priority was asked for, or granted)."""
    try:
        if os.sched_getscheduler(0) != os.SCHED_FIFO:
            return lambda: None
        before = os.sched_getparam(0).sched_priority
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(LOOP_PRIORITY))
    except (AttributeError, OSError):
        return lambda: None

    def restore() -> None:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(before))

    return restore
