"""When a failed call is repeated, how often, and for how long.

A request is repeated only when repeating it cannot do twice what it asks:

* ``repeatable`` requests: every GET; a result (the server counts the same return for a
  sample once and answers it the same, single or in a batch); a lease renewal (it moves the
  expiry to now + lease time, whoever asks how often); pause, resume and stop (they set a
  status). These are retried on any transport error and on 5xx answers.
* ``keyed`` requests: creating an experiment and leasing samples. Repeated blindly they would
  create a second experiment or take more samples, so each call is sent with a fresh
  ``Idempotency-Key``, the same on each of its retries: the server keeps its first answer with
  what it made and answers a repeat with that answer, making nothing new. So these are
  retried like ``repeatable`` ones, even when the connection broke after the server acted.
* ``once`` requests: telemetry (the next pose supersedes it). Retried only when the failure
  happened before the request was sent (no connection could be made).

A 4xx answer is never retried: it is the server refusing this very request. The retry budget
is finite by default; a long-lived agent that must ride out a server restart gives a longer
one.
"""

from __future__ import annotations

import random
from collections.abc import Iterator
from dataclasses import dataclass
from enum import Enum

import httpx


class Safety(Enum):
    REPEATABLE = "repeatable"
    KEYED = "keyed"
    ONCE = "once"


#: Transport errors raised before any byte of the request reached the server.
NOT_SENT = (httpx.ConnectError, httpx.ConnectTimeout, httpx.PoolTimeout)


@dataclass(frozen=True)
class RetryPolicy:
    """Exponential backoff with full jitter, capped, within ``budget`` seconds per call."""

    first: float = 0.2  # s, the first wait's upper end
    factor: float = 2.0
    cap: float = 5.0  # s, the longest wait
    budget: float = 30.0  # s, how long one call keeps trying; finite by default

    def __post_init__(self) -> None:
        if not (self.first > 0 and self.factor >= 1 and self.cap >= self.first):
            raise ValueError("need first > 0, factor ≥ 1 and cap ≥ first")
        if not self.budget >= 0:
            raise ValueError(f"the retry budget must be ≥ 0 s, got {self.budget}")

    def delays(self, rng: random.Random) -> Iterator[float]:
        delay = self.first
        while True:
            yield rng.uniform(0, delay)
            delay = min(self.cap, delay * self.factor)

    def may_repeat(self, safety: Safety, error: Exception | None) -> bool:
        """Whether a call that failed with ``error`` (None: a 5xx answer) may be sent again."""
        if safety is not Safety.ONCE:
            return True
        return isinstance(error, NOT_SENT)


#: No retries at all: the first failure is the answer.
NO_RETRY = RetryPolicy(budget=0.0)
