"""Two replicas starting at once on one PostgreSQL database: one migrates, the other waits for
it before it sets up anything (two sessions that ran ``CREATE TABLE IF NOT EXISTS`` at once
could both fail on the catalogue's unique keys)."""

from __future__ import annotations

import threading

import psycopg

from bench.postgres_cluster import PostgresCluster
from server.store import Store
from server.store.postgres import SCHEMA_LOCK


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
