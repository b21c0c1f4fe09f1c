"""A replica whose link to the other replicas' events was cut tells its subscribers to re-read.

A notification reaches only the sessions listening when it commits: what another replica
commits while this replica's listening session is gone is never delivered to it. So when the
link is back, the replica listens again and publishes a ``reset``, which reaches every stream
whatever it filters and wakes every long poll, so that each reads the current state.
"""

from __future__ import annotations

import asyncio
import queue
import threading
from typing import Any

import psycopg

from bench.postgres_cluster import PostgresCluster
from server.events import EventBus
from server.store import Store
from server.store.notify import RESYNC, Listener


def _nothing(kind: str, data: dict[str, Any]) -> None:
    return None


def test_what_was_sent_while_the_link_was_down_ends_in_a_reset_once_it_is_back(
    postgres_cluster: PostgresCluster,
) -> None:
    url = postgres_cluster.new_database()
    a = Store.open(url)
    got: queue.SimpleQueue[tuple[str, dict[str, Any]]] = queue.SimpleQueue()
    link_up = threading.Event()
    link_up.set()
    sessions: list[int] = []

    def connect() -> Any:
        link_up.wait(10)  # once cut, the link stays down until the test lets it back
        conn = psycopg.connect(url, autocommit=True)
        sessions.append(conn.info.backend_pid)
        return conn

    listener = Listener(url, "b", lambda k, d: got.put((k, d)), connect).start()
    try:
        assert listener.listening.wait(10)
        link_up.clear()
        with psycopg.connect(url, autocommit=True) as admin:
            # returns once that session is gone (PostgreSQL 14 and later)
            assert admin.execute("SELECT pg_terminate_backend(%s, 10000)", sessions).fetchone()
        with a.write() as tx:  # committed while B listens nowhere: never delivered to B
            tx.publish("update", {"experiment_id": 1, "missed": True}, _nothing)
        link_up.set()
        assert got.get(timeout=10) == ("reset", RESYNC)
        assert listener.reconnects == 1 and len(sessions) == 2
        with a.write() as tx:  # and what commits after the link is back arrives again
            tx.publish("update", {"experiment_id": 1, "missed": False}, _nothing)
        assert got.get(timeout=10) == ("update", {"experiment_id": 1, "missed": False})
        assert got.empty()
    finally:
        listener.close()
        a.close()


def test_a_reset_reaches_every_stream_whatever_it_filters_and_wakes_every_long_poll() -> None:
    async def main() -> tuple[list[bytes], bool]:
        bus = EventBus()
        bus.bind(asyncio.get_running_loop())
        stream = bus.stream(None, experiment=7, kinds={"update"})
        opened = await anext(stream)
        poll = asyncio.ensure_future(bus.wait_for_change(7, timeout=30))
        await asyncio.sleep(0)  # the long poll is waiting
        bus.publish("result", {"experiment_id": 7})  # filtered out: not an update
        bus.publish("reset", dict(RESYNC))
        chunk = await asyncio.wait_for(anext(stream), 10)
        await asyncio.wait_for(poll, 10)
        await stream.aclose()
        return [opened, chunk], poll.done()

    (opened, chunk), woken = asyncio.run(main())
    assert opened.startswith(b": stream open")
    assert chunk.startswith(b"event: reset\n") and b"result" not in chunk
    assert woken
