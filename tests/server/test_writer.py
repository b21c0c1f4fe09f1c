"""Group commit: requests share a transaction, yet each one fails alone and events wait for it."""

from __future__ import annotations

import asyncio
import threading
from pathlib import Path

import pytest

from server.store import Store
from server.writer import GroupWriter

#: group commits hold on either store (tests/server/conftest.py)
STORES = ("sqlite", "postgresql")


def insert(store: Store, reason: str, log: list[str]) -> str:
    with store.write() as tx:
        tx.conn.execute(
            "INSERT INTO rejected_results (sample_id, experiment_id, iteration, return, reason, "
            "received_at) VALUES (1, 1, 0, 1.0, ?, 0)",
            (reason,),
        )
        tx.on_commit(lambda: log.append(reason))
        if reason == "bad":
            raise ValueError("this one fails")
    return reason


def reasons(store: Store) -> list[str]:
    with store.read() as r:
        return [x[0] for x in r.conn.execute("SELECT reason FROM rejected_results ORDER BY id")]


def test_one_failing_request_rolls_back_alone(store_location: str) -> None:
    store = Store.open(store_location)
    writer = GroupWriter(store)
    log: list[str] = []
    entered, gate = threading.Event(), threading.Event()

    def hold() -> None:
        entered.set()
        gate.wait(10)

    async def main() -> list[object]:
        # Hold the writer on a first request so the next three queue up into one group.
        first = asyncio.ensure_future(writer.call(hold))
        await asyncio.get_running_loop().run_in_executor(None, entered.wait, 10)
        rest = [
            asyncio.ensure_future(writer.call(lambda r=r: insert(store, r, log)))  # type: ignore[misc]
            for r in ("a", "bad", "c")
        ]
        await asyncio.sleep(0)  # one turn of the loop: each task has queued its request
        gate.set()
        return await asyncio.gather(first, *rest, return_exceptions=True)

    writer.start()
    try:
        results = asyncio.run(main())
    finally:
        writer.close()
    assert results[1] == "a"
    assert isinstance(results[2], ValueError)
    assert results[3] == "c"
    assert reasons(store) == ["a", "c"]
    assert log == ["a", "c"]  # hooks of the failed write never run
    assert writer.requests == 4 and writer.batches == 2
    store.close()


def test_hooks_run_only_after_the_group_commits(store_location: str) -> None:
    store = Store.open(store_location)
    seen: list[list[str]] = []
    log: list[str] = []
    with store.group():
        insert(store, "x", log)
        seen.append(list(log))  # still inside the group: not yet durable, not yet announced
    assert seen == [[]] and log == ["x"]
    with pytest.raises(RuntimeError), store.group():
        insert(store, "y", log)
        raise RuntimeError("the whole group fails")
    assert log == ["x"] and reasons(store) == ["x"]
    store.close()


def test_only_groups_with_results_wait_for_the_disk(tmp_path: Path) -> None:
    """Lease-only groups commit without a sync; any group with a durable write syncs (FULL)."""
    store = Store.open(tmp_path / "w.sqlite3")
    conn = store._require_writer()
    level = {1: "NORMAL", 2: "FULL"}
    with store.group(sync=False):
        insert(store, "lease", [])
    assert level[conn.execute("PRAGMA synchronous").fetchone()[0]] == "NORMAL"
    with store.group(sync=True):
        insert(store, "result", [])
    assert level[conn.execute("PRAGMA synchronous").fetchone()[0]] == "FULL"
    with store.group(sync=False):
        pass
    insert(store, "plain write", [])  # a write outside any group uses the configured level
    assert level[conn.execute("PRAGMA synchronous").fetchone()[0]] == "FULL"
    assert reasons(store) == ["lease", "result", "plain write"]
    store.close()
