"""Leases on the learner's injected clock: exact expiries, no sleep windows."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from server.errors import Conflict
from server.learner import MAX_RETRY_AFTER, ExperimentSpec, Learner
from server.store import Store


class Clock:
    def __init__(self, now: float = 1000.0) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now


LEASE = 10.0
#: leases hold on either store (tests/server/conftest.py)
STORES = ("sqlite", "postgresql")


@pytest.fixture
def clock() -> Clock:
    return Clock()


@pytest.fixture
def learner(store_location: str, clock: Clock) -> Iterator[Learner]:
    store = Store.open(store_location)
    try:
        yield Learner(store, clock=clock)
    finally:
        store.close()


def experiment(learner: Learner, n: int = 2) -> int:
    spec = ExperimentSpec(
        name="e", task="t", method="ephe-ab-mean", param_names=["a"], eta0=[0.0], sigma0=[1.0],
        n_per_iteration=n, lease_seconds=LEASE,
    )  # fmt: skip
    return learner.create_experiment(spec).row.id


def test_renewal_moves_the_expiry_to_now_plus_the_lease(learner: Learner, clock: Clock) -> None:
    eid = experiment(learner)
    s = learner.lease(eid, 1, "robot").samples[0]
    assert s.lease_expires_at == clock.now + LEASE
    clock.now += 4.0
    renewed = learner.extend_lease(s.id, "robot")
    assert renewed.lease_expires_at == clock.now + LEASE
    assert renewed.lease_expires_at > s.lease_expires_at  # strictly later: it moved
    clock.now += 4.0
    again = learner.extend_lease(s.id, "robot")
    assert again.lease_expires_at == clock.now + LEASE > renewed.lease_expires_at
    with learner.store.read() as r:  # what is stored, not only what is answered
        stored = r.sample(s.id)
    assert stored is not None and stored.lease_expires_at == again.lease_expires_at
    with pytest.raises(Conflict, match="leased to 'robot'"):
        learner.extend_lease(s.id, "someone")


def test_a_renewed_lease_keeps_its_sample_past_the_first_expiry(
    learner: Learner, clock: Clock
) -> None:
    eid = experiment(learner, n=2)
    s = learner.lease(eid, 1, "robot").samples[0]
    other = learner.lease(eid, 1, "other").samples[0]  # the iteration's other sample
    clock.now += LEASE - 1
    learner.extend_lease(s.id, "robot")
    clock.now += 2  # past the first expiry, before the renewed one
    # only the sample whose lease was not renewed is free again
    assert [x.id for x in learner.lease(eid, 2, "thief").samples] == [other.id]


def test_another_agent_takes_a_sample_only_at_its_expiry(learner: Learner, clock: Clock) -> None:
    eid = experiment(learner, n=2)
    held = learner.lease(eid, 2, "dead").samples[0]
    assert held.lease_expires_at is not None
    clock.now = held.lease_expires_at - 0.001
    early = learner.lease(eid, 1, "alive")
    assert early.samples == () and early.next == "wait"
    clock.now = held.lease_expires_at
    taken = learner.lease(eid, 1, "alive").samples
    assert [s.id for s in taken] == [held.id] and taken[0].lease_agent == "alive"
    assert taken[0].lease_count == 2
    # the old holder lost it: it may no longer renew it
    with pytest.raises(Conflict, match="leased to 'alive'"):
        learner.extend_lease(held.id, "dead")


def test_retry_after_is_the_time_to_the_earliest_expiry(learner: Learner, clock: Clock) -> None:
    eid = experiment(learner, n=2)
    learner.lease(eid, 1, "a")  # expires at t0 + 10
    clock.now += 3.0
    learner.lease(eid, 1, "b")  # expires at t0 + 13
    clock.now += 4.0  # 3 s before the first expiry
    assert learner.lease(eid, 1, "c").retry_after == 3.0
    clock.now += 2.5
    assert learner.lease(eid, 1, "c").retry_after == 0.5
    clock.now -= 6.0  # 9 s before the first expiry: capped
    assert learner.lease(eid, 1, "c").retry_after == MAX_RETRY_AFTER
