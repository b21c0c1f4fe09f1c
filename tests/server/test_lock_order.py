"""Two replicas' group commits never deadlock on PostgreSQL, whatever order they lock in.

A group commit holds every row lock its requests took until it commits. Two replicas whose
groups lock two experiments in opposite orders would wait for each other forever (PostgreSQL
would fail one of them after ``deadlock_timeout``). Experiment rows are locked in one order
instead (ascending ids; a lock out of that order does not wait, and its request is run again
in the writer's next group), so each of these requests is answered once, successfully, and
each result's event is published once.
"""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import psycopg
import pytest

from bench.postgres_cluster import PostgresCluster
from server.learner import ExperimentSpec, Learner, ResultIn, ResultOutcome
from server.store import SampleRow, Store, faults
from server.writer import ATTEMPTS, GroupWriter

Events = list[tuple[str, dict[str, Any]]]


def spec(name: str) -> ExperimentSpec:
    return ExperimentSpec(
        name=name, task="t", method="ephe-ab-mean", param_names=["a"], eta0=[0.0], sigma0=[1.0],
        n_per_iteration=4, lease_seconds=1.0,
    )  # fmt: skip


class Replica:
    def __init__(self, url: str, clock: Callable[[], float]) -> None:
        self.events: Events = []
        self.store = Store.open(url)
        self.learner = Learner(
            self.store, clock=clock, publish=lambda k, d: self.events.append((k, d))
        )
        self.writer = GroupWriter(self.store)

    def close(self) -> None:
        self.writer.close()
        self.store.close()


@pytest.fixture
def pair(postgres_cluster: PostgresCluster) -> Iterator[tuple[Replica, Replica, list[float]]]:
    url = postgres_cluster.new_database()
    with psycopg.connect(url, autocommit=True) as conn:
        # today's code then fails in a tenth of a second, not a second
        conn.execute(f"ALTER DATABASE {url.rsplit('/', 1)[1]} SET deadlock_timeout = '100ms'")
    now = [1000.0]
    a, b = Replica(url, lambda: now[0]), Replica(url, lambda: now[0])
    try:
        yield a, b, now
    finally:
        a.close()
        b.close()


def post(replica: Replica, sample: SampleRow, then: Callable[[], object] = lambda: None) -> Any:
    def request() -> ResultOutcome:
        outcome = replica.learner.post_result(sample.id, ResultIn(float(sample.id), agent="x"))
        then()  # the group goes on holding this request's row locks
        return outcome

    return request


async def in_one_group_each(*groups: tuple[Replica, list[Callable[[], Any]]]) -> list[Any]:
    """Queue each replica's requests before its writer starts: each list is one group."""
    tasks = [asyncio.ensure_future(r.writer.call(fn)) for r, fns in groups for fn in fns]
    await asyncio.sleep(0)  # one turn of the loop: every task has queued its request
    for r, _ in groups:
        r.writer.start()
    return await asyncio.gather(*tasks, return_exceptions=True)


def two_experiments(replica: Replica) -> tuple[int, int]:
    """Two experiments of N = 4 (a few results complete no iteration); their ids, ascending."""
    one, two = (replica.learner.create_experiment(spec(n)).row.id for n in ("one", "two"))
    return one, two


def answered(store: Store, ids: list[int]) -> dict[int, float | None]:
    with store.read() as r:
        return {i: s.ret for i in ids if (s := r.sample(i)) is not None}


def test_groups_that_lock_two_experiments_in_opposite_orders_all_commit(
    pair: tuple[Replica, Replica, list[float]],
) -> None:
    a, b, _ = pair
    e1, e2 = two_experiments(a)
    s1 = a.learner.lease(e1, 2, "x").samples
    s2 = a.learner.lease(e2, 2, "x").samples
    # both groups hold their first experiment's row when they ask for the other's
    both = threading.Barrier(2, timeout=10)
    results = asyncio.run(
        in_one_group_each(
            (a, [post(a, s1[0], both.wait), post(a, s2[0])]),
            (b, [post(b, s2[1], both.wait), post(b, s1[1])]),
        )
    )
    assert all(isinstance(r, ResultOutcome) for r in results), results
    ids = [s1[0].id, s2[0].id, s2[1].id, s1[1].id]
    assert [r.sample_id for r in results] == ids
    assert answered(a.store, ids) == {i: float(i) for i in ids}
    # each result's event once: nothing of a request run again was published twice
    published = sorted(d["sample_id"] for r in (a, b) for k, d in r.events if k == "result")
    assert published == sorted(ids)
    assert b.writer.batches == 2  # the request out of order ran again, in the next group


def test_a_late_result_does_not_wait_for_a_sample_another_replica_is_leasing(
    pair: tuple[Replica, Replica, list[float]],
) -> None:
    a, b, now = pair
    e1, e2 = two_experiments(a)
    late = a.learner.lease(e1, 1, "x").samples[0]
    other = a.learner.lease(e2, 2, "x").samples
    now[0] += 10.0  # the lease of ``late`` expired: B hands its sample out again
    both = threading.Barrier(2, timeout=10)

    def lease_again() -> Any:
        lease = b.learner.lease(e1, 1, "y")
        both.wait()  # B's open group holds the sample's row while A posts its late result
        return lease

    results = asyncio.run(
        in_one_group_each(
            (a, [post(a, other[0], both.wait), post(a, late)]),
            (b, [lease_again, post(b, other[1])]),
        )
    )
    assert not any(isinstance(r, BaseException) for r in results), results
    assert [s.id for s in results[2].samples] == [late.id]
    assert answered(a.store, [late.id, other[0].id, other[1].id]) == {
        late.id: float(late.id),
        other[0].id: float(other[0].id),
        other[1].id: float(other[1].id),
    }


@pytest.mark.parametrize(
    "error",
    [
        psycopg.errors.LockNotAvailable,  # a NOWAIT out of the order
        psycopg.errors.DeadlockDetected,
        psycopg.errors.SerializationFailure,
        psycopg.errors.UniqueViolation,  # a key another replica inserted at once
    ],
)
def test_another_replicas_hold_is_contention_and_a_lost_link_a_failed_commit(
    error: type[psycopg.Error],
) -> None:
    assert isinstance(faults.as_fault(error("held")), faults.Contended)
    assert type(faults.as_fault(psycopg.errors.AdminShutdown("gone"))) is faults.CommitFailed


def test_a_request_that_keeps_meeting_contention_is_answered_with_it_after_its_last_run(
    tmp_path: Path,
) -> None:
    store = Store.open(tmp_path / "s.sqlite3")
    writer = GroupWriter(store).start()
    runs: list[int] = []

    def contended() -> None:
        with store.write():
            runs.append(1)
            raise faults.Contended("held")

    async def main() -> list[Any]:
        return await asyncio.gather(writer.call(contended), return_exceptions=True)

    try:
        (outcome,) = asyncio.run(main())
    finally:
        writer.close()
        store.close()
    assert isinstance(outcome, faults.Contended)
    assert len(runs) == ATTEMPTS and writer.batches == ATTEMPTS
