"""The group writer's batches, made deterministic by queueing the requests before its thread
starts: how many share a commit, at which sync level, where a stop falls, and who is answered
(and whose events run) once per group."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

from server.errors import Conflict
from server.store import Store
from server.writer import GroupWriter
from tests.server.test_writer import insert, reasons


def queue(
    writer: GroupWriter, loop: asyncio.AbstractEventLoop, fn: Callable[[], Any], sync: bool = True
) -> asyncio.Future[Any]:
    """Queue a request as :meth:`GroupWriter.call` does, without awaiting it yet."""
    future: asyncio.Future[Any] = loop.create_future()
    writer._queue.put((fn, future, loop, sync))
    return future


def run(loop: asyncio.AbstractEventLoop, futures: list[asyncio.Future[Any]]) -> list[Any]:
    async def settle() -> list[Any]:
        return await asyncio.wait_for(asyncio.gather(*futures, return_exceptions=True), 30)

    return loop.run_until_complete(settle())


def test_a_queue_longer_than_a_batch_is_cut_into_batches(store: Store) -> None:
    writer = GroupWriter(store, max_batch=2)
    loop = asyncio.new_event_loop()
    # each request says how many groups had committed when it ran: its group's number
    futures = [queue(writer, loop, lambda: writer.batches) for _ in range(5)]
    writer.start()
    try:
        assert run(loop, futures) == [0, 0, 1, 1, 2]
    finally:
        writer.close()
        loop.close()
    assert (writer.batches, writer.requests) == (3, 5)


def test_a_close_queued_behind_requests_answers_them_and_stops(store: Store) -> None:
    writer = GroupWriter(store)
    loop = asyncio.new_event_loop()
    ran: list[str] = []
    before = [queue(writer, loop, lambda n=n: ran.append(n) or n) for n in ("a", "b")]  # type: ignore[func-returns-value]
    writer._queue.put(None)
    after = queue(writer, loop, lambda: ran.append("c"))
    writer.start()
    try:
        assert run(loop, before) == ["a", "b"]
        writer._thread.join(30)
        assert not writer._thread.is_alive()
    finally:
        loop.close()
    assert ran == ["a", "b"] and not after.done()  # nothing after the stop runs
    assert writer.batches == 1


def test_a_group_syncs_if_any_of_its_requests_asks(store: Store) -> None:
    writer = GroupWriter(store)
    loop = asyncio.new_event_loop()

    def level() -> int:
        return int(store._require_writer().execute("PRAGMA synchronous").fetchone()[0])

    mixed = [queue(writer, loop, level, sync=False), queue(writer, loop, level, sync=True)]
    writer.start()
    try:
        assert run(loop, mixed) == [2, 2]  # FULL for both: they share one commit
        leases = [queue(writer, loop, level, sync=False) for _ in range(2)]
        assert run(loop, leases) == [1, 1]  # NORMAL: nothing durable is lost in a power cut
    finally:
        writer.close()
        loop.close()


def test_each_event_of_a_group_runs_once_whichever_loops_await_it(store: Store) -> None:
    writer = GroupWriter(store)
    first, second = asyncio.new_event_loop(), asyncio.new_event_loop()
    log: list[str] = []
    a = queue(writer, first, lambda: insert(store, "a", log))
    b = queue(writer, second, lambda: insert(store, "b", log))
    writer.start()
    try:
        run(first, [a])
        run(second, [b])
    finally:
        writer.close()
        first.close()
        second.close()
    assert sorted(log) == ["a", "b"] and writer.batches == 1


def test_an_abandoned_request_does_not_keep_the_others_of_its_group_waiting(
    store: Store,
) -> None:
    writer = GroupWriter(store)
    loop = asyncio.new_event_loop()
    gone = queue(writer, loop, lambda: "nobody waits")
    gone.cancel()  # its client went away
    kept = queue(writer, loop, lambda: "answered")
    writer.start()
    try:
        assert run(loop, [kept]) == ["answered"]
    finally:
        writer.close()
        loop.close()


def test_a_refusal_keeps_its_record_and_a_failure_keeps_nothing(store: Store) -> None:
    writer = GroupWriter(store)
    loop = asyncio.new_event_loop()
    log: list[str] = []

    def refuse() -> None:
        insert(store, "refused", log)  # the learner records a refused result, then refuses
        raise Conflict("kept on record and not used")

    def fail() -> None:
        insert(store, "half done", log)
        raise RuntimeError("a bug half-way")

    futures = [queue(writer, loop, refuse), queue(writer, loop, fail)]
    writer.start()
    try:
        refused, failed = run(loop, futures)
    finally:
        writer.close()
        loop.close()
    assert isinstance(refused, Conflict) and isinstance(failed, RuntimeError)
    # raised to the awaiting request, not answered as its result
    assert [f.exception() for f in futures] == [refused, failed]
    assert reasons(store) == ["refused"]
    assert log == ["refused"]  # the refusal's record is durable, so its event runs


def test_the_writer_thread_is_named_and_never_keeps_the_process_alive(store: Store) -> None:
    """Its name is what a thread dump or a log line shows; as a daemon, a server that exits
    without closing it (a crash in start-up) is not held open by it."""
    writer = GroupWriter(store)
    assert writer._thread.name == "ephe-writer"
    assert writer._thread.daemon is True
