"""The writer's answer to another replica's locks, on a recording store: a request that met them
(``Contended``) rolls back alone, the rest of its group is answered, and it runs again alone,
patient (waiting for its locks), up to ``ATTEMPTS`` times in all; after the last it is
answered with the fault. No database: the store double records each group it is asked for."""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import pytest

from server.store.faults import Contended
from server.writer import ATTEMPTS, GroupWriter


class GroupStore:
    """What the writer uses of a store: groups (recorded with their ``patient``) and savepoints."""

    def __init__(self) -> None:
        self.groups: list[bool] = []

    @contextmanager
    def group(
        self, *, sync: bool = True, run_hooks: bool = True, patient: bool = False
    ) -> Iterator[list[Callable[[], None]]]:
        self.groups.append(patient)
        yield []

    @contextmanager
    def savepoint(self) -> Iterator[list[Callable[[], None]]]:
        yield []


def contended(times: int, value: str) -> Callable[[], str]:
    """A request that meets the locks ``times`` times, then answers ``value``."""
    left = [times]

    def fn() -> str:
        if left[0] > 0:
            left[0] -= 1
            raise Contended("another replica holds the row")
        return value

    return fn


async def answers(store: GroupStore, *requests: Callable[[], Any]) -> list[Any]:
    """Each request's answer: its value, or ``("raised", error)``."""
    writer = GroupWriter(store)  # type: ignore[arg-type]
    # queued before the thread starts, so they share the first group
    calls = [asyncio.ensure_future(writer.call(fn)) for fn in requests]
    await asyncio.sleep(0)
    writer.start()
    got: list[Any] = []
    try:
        for call in calls:
            try:
                got.append(await call)
            except Exception as e:
                got.append(("raised", e))
        return got
    finally:
        writer.close()


def test_a_contended_request_runs_again_alone_and_patient_while_its_group_is_answered() -> None:
    store = GroupStore()
    got = asyncio.run(answers(store, contended(2, "late"), lambda: "on time"))
    assert got == ["late", "on time"]
    # the shared group (not patient), then the contended request alone, patient, twice
    assert store.groups == [False, True, True]


def test_a_request_contended_every_time_runs_attempts_times_and_is_answered_the_fault() -> None:
    store = GroupStore()
    got = asyncio.run(answers(store, contended(ATTEMPTS + 5, "never"), lambda: "other"))
    assert got[0][0] == "raised" and isinstance(got[0][1], Contended) and got[1] == "other"
    assert store.groups == [False] + [True] * (ATTEMPTS - 1)


@pytest.mark.parametrize("meets", [1, ATTEMPTS - 1])
def test_a_request_answered_within_its_attempts_gets_its_value(meets: int) -> None:
    store = GroupStore()
    assert asyncio.run(answers(store, contended(meets, "done"))) == ["done"]
    assert len(store.groups) == meets + 1
