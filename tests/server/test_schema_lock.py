"""Two replicas starting at once on one PostgreSQL database: one migrates, the other waits for
it before it sets up anything (two sessions that ran ``CREATE TABLE IF NOT EXISTS`` at once
could both fail on the catalogue's unique keys)."""

from __future__ import annotations

import queue
import threading
from typing import Any

import psycopg

from bench.postgres_cluster import PostgresCluster
from server.store import Store, schema
from server.store.postgres import SCHEMA_LOCK, Postgres


def test_a_start_sets_up_nothing_while_another_replica_migrates(
    postgres_cluster: PostgresCluster,
) -> None:
    url = postgres_cluster.new_database()
    with psycopg.connect(url, autocommit=True) as other:
        other.execute("SELECT pg_advisory_lock(%s)", [SCHEMA_LOCK])  # another start migrating
        opened: list[Store] = []
        start = threading.Thread(target=lambda: opened.append(Store.open(url)))
        start.start()
        waiting = (
            "SELECT count(*) FROM pg_locks WHERE locktype = 'advisory' AND NOT granted AND "
            "database = (SELECT oid FROM pg_database WHERE datname = current_database())"
        )
        while other.execute(waiting).fetchone() == (0,):  # until the start waits for the lock
            assert start.is_alive()
        tables = "SELECT count(*) FROM information_schema.tables WHERE table_schema = 'public'"
        assert other.execute(tables).fetchone() == (0,)
        other.execute("SELECT pg_advisory_unlock(%s)", [SCHEMA_LOCK])
        start.join(30)
    (store,) = opened
    store.close()


class _Recording:
    def __init__(self, real: Any) -> None:
        self.real, self.sent = real, []

    def execute(self, sql: str, parameters: Any = (), /) -> Any:
        self.sent.append(sql)
        return self.real.execute(sql, parameters)


def test_every_transaction_of_a_start_begins_with_the_schema_lock(
    postgres_cluster: PostgresCluster,
) -> None:
    dialect = Postgres(postgres_cluster.new_database())
    conn = dialect.connect()
    recording = _Recording(conn)
    try:
        applied = schema.apply_migrations(recording, schema.MIGRATIONS, dialect)  # type: ignore[arg-type]
    finally:
        conn.close()
    assert applied == [m[0] for m in schema.MIGRATIONS]
    begins = [i for i, sql in enumerate(recording.sent) if sql == "BEGIN"]
    assert len(begins) == 1 + len(schema.MIGRATIONS)  # the setup's, then one per migration
    assert all(recording.sent[i + 1] == "SELECT pg_advisory_xact_lock(?)" for i in begins)


def test_a_store_never_hears_its_own_events_back(postgres_cluster: PostgresCluster) -> None:
    url = postgres_cluster.new_database()
    a, b = Store.open(url), Store.open(url)
    heard_a: queue.SimpleQueue[tuple[str, Any]] = queue.SimpleQueue()
    heard_b: queue.SimpleQueue[tuple[str, Any]] = queue.SimpleQueue()
    stops = [a.listen(lambda k, d: heard_a.put((k, d))), b.listen(lambda k, d: heard_b.put((k, d)))]
    try:
        with a.write() as tx:
            tx.publish("update", {"experiment_id": 1}, lambda k, d: None)
        assert heard_b.get(timeout=10) == ("update", {"experiment_id": 1})
        with b.write() as tx:
            tx.publish("update", {"experiment_id": 2}, lambda k, d: None)
        # each listener hears in commit order: an echo of its own would come first
        assert heard_a.get(timeout=10) == ("update", {"experiment_id": 2})
        a.relay("mark", {})
        assert heard_b.get(timeout=10) == ("mark", {})
    finally:
        for stop in stops:
            stop()
        a.close()
        b.close()
    assert heard_a.empty() and heard_b.empty()
