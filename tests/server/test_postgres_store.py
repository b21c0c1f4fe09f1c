"""The store on PostgreSQL: its events reach the other replicas whole, its durability levels,
its migrations, and a database of something else is refused."""

from __future__ import annotations

import threading
from typing import Any

import psycopg
import pytest

from bench.postgres_cluster import PostgresCluster
from server.store import MIGRATIONS, Store, StoreDamaged
from server.store.notify import FRAME_CHARS, Joiner, Notice, frames


def _nothing(kind: str, data: dict[str, Any]) -> None:
    return None


def test_a_large_event_is_cut_into_frames_that_join_back_whole() -> None:
    # an update at dimension 256: well over one notification's 8,000 bytes
    eta = [i / 7 for i in range(256)]
    big = {"experiment_id": 1, "update": {"eta": eta, "sigma": [1 + x for x in eta]}}
    small = {"experiment_id": 1, "sample_id": 7}
    sent = frames("b", 1, [Notice("update", big, _nothing), Notice("result", small, _nothing)])
    assert len(sent) >= 2 and all(len(f.encode()) < 8000 for f in sent)
    assert all(len(f.split(" ", 4)[4]) <= FRAME_CHARS for f in sent)
    joiner = Joiner("a")
    got = [e for f in sent for e in joiner.add(f)]
    assert got == [("update", big), ("result", small)]
    assert [e for f in sent for e in Joiner("b").add(f)] == []  # its own are not repeated


def test_frames_with_a_gap_are_dropped_not_guessed() -> None:
    sent = frames("b", 1, [Notice("update", {"x": "y" * 3 * FRAME_CHARS}, _nothing)])
    joiner = Joiner("a")
    assert joiner.add(sent[0]) == [] and joiner.add(sent[2]) == []
    assert joiner.add(sent[1]) == []  # the message is gone; a new one still joins
    assert joiner.add(frames("b", 2, [Notice("k", {"n": 1}, _nothing)])[0]) == [("k", {"n": 1})]


def test_a_committed_event_reaches_the_other_replica_and_a_rolled_back_one_does_not(
    postgres_cluster: PostgresCluster,
) -> None:
    url = postgres_cluster.new_database()
    a, b = Store.open(url), Store.open(url)
    got: list[tuple[str, dict[str, Any]]] = []
    arrived = threading.Event()

    def on_b(kind: str, data: dict[str, Any]) -> None:
        got.append((kind, data))
        arrived.set()

    stop = b.listen(on_b)
    try:
        with pytest.raises(RuntimeError), a.write() as tx:
            tx.publish("update", {"rolled": "back"}, _nothing)
            raise RuntimeError("this write rolls back")
        big = {"experiment_id": 3, "eta": list(range(3000))}
        with a.write() as tx:
            tx.publish("update", big, _nothing)
        assert arrived.wait(10)
        assert got == [("update", big)]
        arrived.clear()
        a.relay("telemetry", {"experiment_id": 3, "pose": [0.1, 0.2]})  # not stored: at once
        assert arrived.wait(10)
        assert got[-1] == ("telemetry", {"experiment_id": 3, "pose": [0.1, 0.2]})
    finally:
        stop()
        a.close()
        b.close()


def test_migrations_are_applied_once_with_their_records(
    postgres_cluster: PostgresCluster,
) -> None:
    url = postgres_cluster.new_database()
    first = Store.open(url)
    assert first.schema_version() == MIGRATIONS[-1][0]
    again = Store.open(url)
    assert again.migrate() == [] and again.store_id == first.store_id
    with again.read() as r:
        versions = [v for (v,) in r.conn.execute("SELECT version FROM schema_migrations")]
    assert sorted(versions) == [m[0] for m in MIGRATIONS]
    first.close()
    again.close()


def test_a_database_of_something_else_is_refused(postgres_cluster: PostgresCluster) -> None:
    url = postgres_cluster.new_database()
    with psycopg.connect(url, autocommit=True) as conn:
        conn.execute("CREATE TABLE invoices (id integer)")
    with pytest.raises(StoreDamaged, match="invoices"):
        Store.open(url)


@pytest.mark.parametrize("command", ["check", "backup"])
def test_check_and_backup_refuse_a_database_url_and_say_what_to_use(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from server.cli import main

    extra = ["--out", "x.sqlite3"] if command == "backup" else []
    assert main([command, "--db", "postgresql://lab@db/ephe", *extra]) != 0
    assert "pg_dump" in capsys.readouterr().err
