"""The store's queries and statements, called directly, against values worked out by hand.

Each test builds a small iteration (a few samples, leased and answered at given times) and
checks what every query answers, including at its boundaries (a lease that expires exactly
now is free; an answered sample holds no lease; the best return of ties is the first sample),
on either store; the backups and the file checks are SQLite's.
"""

from __future__ import annotations

import math
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from server.store import RejectedRow, Store, StoreDamaged, UpdateRow, dumps, faults, integrity
from server.store.backup import backup
from server.store.rows import EXPERIMENTS

SPEC: dict[str, Any] = {
    "name": "n",
    "task": "t",
    "method": "ephe-ab-mean",
    "param_names": ["a"],
    "eta0": [0.0],
    "sigma0": [1.0],
    "n_per_iteration": 4,
    "options": {},
    "max_iterations": None,
    "seed": 1,
    "bounds": None,
    "lease_seconds": 10.0,
    "episodes_per_theta": 1,
    "tags": [],
    "note": "",
}


#: the queries answer the same on either store (tests/server/conftest.py)
STORES = ("sqlite", "postgresql")


@pytest.fixture
def file_store(tmp_path: Path) -> Iterator[Store]:
    """An SQLite file's store: what a backup copies."""
    s = Store.open(tmp_path / "s.sqlite3")
    try:
        yield s
    finally:
        s.close()


def new_experiment(store: Store, n: int = 4, iteration: int = 0) -> tuple[int, list[int]]:
    """An experiment with ``n`` samples θ = 0, 1, ... in ``iteration``; their ids."""
    with store.write() as tx:
        eid = tx.insert_experiment(SPEC, state={"eta": [0.0]}, rng_state={"s": 1}, now=1.0)
        tx.insert_samples(eid, iteration, [[float(i)] for i in range(n)])
    with store.read() as r:
        return eid, [s.id for s in r.samples(eid, iteration)]


def answer(store: Store, sample_id: int, ret: float, now: float, **kw: Any) -> None:
    with store.write() as tx:
        tx.answer(
            sample_id,
            ret=ret,
            agent=kw.get("agent", "a"),
            metrics=kw.get("metrics"),
            trajectory_json=kw.get("trajectory"),
            now=now,
        )


def test_a_lease_takes_free_samples_in_order_and_frees_them_at_expiry(store: Store) -> None:
    eid, ids = new_experiment(store)
    with store.write() as tx:
        first = tx.lease(eid, 0, 2, "a", now=10.0, expires_at=20.0)
    assert [(s.id, s.idx) for s in first] == [(ids[0], 0), (ids[1], 1)]
    assert [(s.lease_agent, s.leased_at, s.lease_expires_at, s.lease_count) for s in first] == [
        ("a", 10.0, 20.0, 1)
    ] * 2
    with store.write() as tx:
        rest = tx.lease(eid, 0, 5, "b", now=19.5, expires_at=29.5)
        assert tx.lease(eid, 0, 5, "c", now=19.9, expires_at=30.0) == []  # none free
    assert [s.idx for s in rest] == [2, 3]
    answer(store, ids[0], 1.0, now=19.0)  # answered samples are never leased again
    with store.write() as tx:
        again = tx.lease(eid, 0, 5, "c", now=20.0, expires_at=30.0)  # expiry == now: free
    assert [(s.idx, s.lease_agent, s.lease_count) for s in again] == [(1, "c", 2)]
    with store.read() as r:
        assert r.progress(eid, 0, now=20.0) == (1, 3, 0)
        assert r.progress(eid, 0, now=29.5) == (1, 1, 2)  # the lease at 29.5 is over
        assert r.progress(eid, 0, now=100.0) == (1, 0, 3)
        assert r.progress(eid, 1, now=20.0) == (0, 0, 0)


def test_the_earliest_expiry_is_of_an_unanswered_lease_still_running(store: Store) -> None:
    eid, ids = new_experiment(store)
    with store.read() as r:
        assert r.earliest_lease_expiry(eid, 0, now=0.0) is None  # nothing leased
    with store.write() as tx:
        tx.lease(eid, 0, 1, "a", now=0.0, expires_at=5.0)
        tx.lease(eid, 0, 1, "a", now=0.0, expires_at=7.0)
        tx.lease(eid, 0, 1, "a", now=0.0, expires_at=9.0)
        tx.extend_lease(ids[2], 8.0)  # the third only: the others keep theirs
    answer(store, ids[0], 1.0, now=1.0)
    with store.read() as r:
        assert [s.lease_expires_at for s in r.samples(eid, 0)] == [5.0, 7.0, 8.0, None]
        assert r.earliest_lease_expiry(eid, 0, now=1.0) == 7.0  # the answered 5.0 holds none
        assert r.earliest_lease_expiry(eid, 0, now=7.0) == 8.0  # 7.0 is over at 7.0
        assert r.earliest_lease_expiry(eid, 0, now=8.0) is None
        assert r.earliest_lease_expiry(eid, 1, now=1.0) is None


def test_samples_are_paged_by_index(store: Store) -> None:
    eid, ids = new_experiment(store, n=5)
    with store.read() as r:
        assert [s.idx for s in r.samples(eid, 0)] == [0, 1, 2, 3, 4]
        assert [s.idx for s in r.samples(eid, 0, after=1)] == [2, 3, 4]
        assert [s.idx for s in r.samples(eid, 0, after=1, limit=2)] == [2, 3]
        assert r.samples(eid, 1) == []
        assert r.iteration_theta_texts(eid, 0) == ["[0.0]", "[1.0]", "[2.0]", "[3.0]", "[4.0]"]
        assert r.sample(ids[3]) == r.samples(eid, 0)[3]
        assert r.sample(10_000) is None


def test_answers_their_details_and_the_trajectory_queries(store: Store) -> None:
    eid, ids = new_experiment(store)
    traj = '{"t": [0.0, 0.1]}'
    answer(store, ids[0], 2.0, now=5.0, metrics={"m": 1}, trajectory=traj)
    answer(store, ids[1], 3.0, now=4.0, trajectory=traj)  # best, answered earlier
    answer(store, ids[2], 3.0, now=6.0, trajectory=traj)  # a tie with it, answered latest
    answer(store, ids[3], 9.0, now=7.0)  # the best return has no trajectory
    with store.read() as r:
        assert r.iteration_returns(eid, 0) == [2.0, 3.0, 3.0, 9.0]
        assert r.answered_count(eid, 0) == 4
        assert r.answered_count(eid, 1) == 0
        assert r.sample_details(ids[0]) == ({"m": 1}, {"t": [0.0, 0.1]}, True)
        assert r.sample_details(ids[3]) == (None, None, False)
        assert r.sample_details(10_000) == (None, None, False)
        assert r.trajectory_flags(eid, 0) == {
            ids[0]: True,
            ids[1]: True,
            ids[2]: True,
            ids[3]: False,
        }
        assert r.trajectory_flags(eid, 0, after=0, limit=2) == {ids[1]: True, ids[2]: True}
        assert r.trajectory_sample(eid, 0, "best") == ids[1]  # ties: the first sample
        assert r.trajectory_sample(eid, 0, "latest") == ids[2]
        assert r.trajectory_sample(eid, 1, "best") is None
        assert r.latest_trajectory_iteration(eid) == 0
        sample = r.sample(ids[0])
        assert sample is not None
        assert (sample.ret, sample.agent, sample.answered_at) == (2.0, "a", 5.0)


def test_the_latest_trajectory_iteration_skips_unanswered_and_untraced(store: Store) -> None:
    eid, ids = new_experiment(store)
    with store.read() as r:
        assert r.latest_trajectory_iteration(eid) is None
    with store.write() as tx:
        tx.insert_samples(eid, 1, [[0.0], [1.0]])
        tx.insert_samples(eid, 2, [[0.0]])
    with store.read() as r:
        later = [s.id for s in r.samples(eid, 1)] + [s.id for s in r.samples(eid, 2)]
    answer(store, ids[0], 1.0, now=1.0, trajectory="[]")
    answer(store, later[0], 1.0, now=2.0)  # iteration 1: answered, no trajectory
    answer(store, later[2], 1.0, now=3.0, trajectory="[]")  # iteration 2
    with store.read() as r:
        assert r.latest_trajectory_iteration(eid) == 2
        assert r.trajectory_sample(eid, 1, "latest") is None
        assert r.trajectory_sample(eid, 2, "best") == later[2]


def test_agents_are_counted_by_what_they_did_since(store: Store) -> None:
    eid, ids = new_experiment(store)
    with store.write() as tx:
        tx.lease(eid, 0, 2, "a", now=10.0, expires_at=20.0)
        tx.lease(eid, 0, 1, "b", now=12.0, expires_at=22.0)
    answer(store, ids[0], 1.0, now=15.0, agent="a")
    answer(store, ids[1], 1.0, now=16.0, agent="a")
    with store.read() as r:
        assert r.agents(eid, since=0.0) == [("a", 16.0, 2), ("b", 12.0, 0)]
        assert r.agents(eid, since=12.0) == [("a", 16.0, 2), ("b", 12.0, 0)]
        assert r.agents(eid, since=15.5) == [("a", 16.0, 1)]
        assert r.agents(eid, since=17.0) == []


def test_status_search_state_and_the_experiments_by_status(store: Store) -> None:
    first, _ = new_experiment(store)
    second, _ = new_experiment(store)
    with store.write() as tx:
        tx.set_status(first, "paused", now=3.0)
        tx.save_search_state(
            second,
            iteration=2,
            status="finished",
            state={"eta": [1.5]},
            rng_state={"s": 2},
            now=4.0,
        )
    with store.read() as r:
        assert [e.id for e in r.experiments()] == [first, second]
        assert [e.id for e in r.experiments("paused")] == [first]
        assert [e.id for e in r.experiments("finished")] == [second]
        assert r.experiments("running") == []
        one, two = r.experiment(first), r.experiment(second)
        assert one is not None and two is not None
        assert (one.status, one.iteration, one.updated_at) == ("paused", 0, 3.0)
        assert (two.status, two.iteration, two.updated_at) == ("finished", 2, 4.0)
        assert r.search_state(first) == ({"eta": [0.0]}, {"s": 1})
        assert r.search_state(second) == ({"eta": [1.5]}, {"s": 2})
        assert r.experiment(10_000) is None
        assert r.store_id() == store.store_id and len(store.store_id) >= 16


def test_updates_since_and_the_latest_rejections_first(store: Store) -> None:
    eid, ids = new_experiment(store)
    rows = [
        UpdateRow(eid, i, (1.0,), 1.0, 0.0, 0.0, 0, None, (0.0,), (1.0,), (1.0,), None, 5.0 + i)
        for i in range(3)
    ]
    with store.write() as tx:
        for row in rows:
            tx.insert_update(row)
        sample = tx.sample(ids[0])
        assert sample is not None
        for k in range(3):
            tx.reject(sample=sample, agent="a", ret=float(k), reason=f"r{k}", metrics=None, now=k)
    with store.read() as r:
        assert r.updates(eid) == rows
        assert r.updates(eid, since=1) == rows[1:]
        assert r.updates(eid + 1) == []
        latest = r.rejected(eid, limit=2)
    assert [(x.ret, x.reason, x.received_at) for x in latest] == [
        (2.0, "r2", 2.0),
        (1.0, "r1", 1.0),
    ]
    assert all(isinstance(x, RejectedRow) and x.sample_id == ids[0] for x in latest)


def test_a_backup_is_a_sound_copy_that_says_what_it_holds(
    file_store: Store, tmp_path: Path
) -> None:
    store = file_store
    new_experiment(store)
    new_experiment(store)
    out = tmp_path / "copies" / "daily" / "b.sqlite3"  # its folders are made
    partial = out.with_name(out.name + ".partial")
    before = time.monotonic()
    report = backup(store.path, out)
    took = time.monotonic() - before
    assert report.out == out
    assert report.bytes == out.stat().st_size > 0
    assert (report.schema_version, report.experiments) == (store.schema_version(), 2)
    assert 0.0 <= report.seconds <= took
    assert not partial.exists()
    copy = sqlite3.connect(out)
    assert copy.execute("PRAGMA journal_mode").fetchone()[0] == "delete"  # one file
    assert copy.execute("SELECT COUNT(*) FROM samples").fetchone()[0] == 8
    copy.close()
    again = Store.open(out)
    assert again.store_id == store.store_id
    again.close()
    # an interrupted backup's leftover is not built upon; an older backup is replaced
    partial.write_bytes(b"half of an earlier copy")
    new_experiment(store)
    assert backup(store.path, out).experiments == 3
    assert not partial.exists()


def test_a_backup_that_is_not_sound_in_full_is_not_put_in_place(
    file_store: Store, tmp_path: Path
) -> None:
    """The copy passes the full check (indexes, foreign keys), not only the quick one that
    the store passed at the start."""
    store = file_store
    new_experiment(store)
    store.close()
    raw = sqlite3.connect(store.path)  # foreign keys are not enforced on this connection
    raw.execute(
        "INSERT INTO samples (experiment_id, iteration, idx, theta) VALUES (99, 0, 0, '[]')"
    )
    raw.commit()
    raw.close()
    Store.open(store.path).close()  # the quick check at the start does not look at keys
    out = tmp_path / "b.sqlite3"
    with pytest.raises(StoreDamaged, match="foreign key"):
        backup(store.path, out)
    assert not out.exists()


def test_a_rollback_that_fails_means_nothing_was_left_to_undo() -> None:
    class Refusing:
        in_transaction = True
        rolled = 0

        def execute(self, sql: str, parameters: Any = (), /) -> Any:
            self.rolled += sql == "ROLLBACK"
            raise sqlite3.OperationalError("cannot rollback - no transaction is active")

    conn = Refusing()
    faults.rollback(conn)  # type: ignore[arg-type]
    assert conn.rolled == 1


def test_a_backup_refuses_a_missing_store_itself_and_a_damaged_one(tmp_path: Path) -> None:
    db = tmp_path / "s.sqlite3"
    with pytest.raises(FileNotFoundError, match="no such store"):
        backup(db, tmp_path / "b.sqlite3")
    Store.open(db).close()
    with pytest.raises(
        ValueError, match=r"^the backup must go to another file than the store itself$"
    ):
        backup(db, tmp_path / "." / "s.sqlite3")
    other = tmp_path / "other.sqlite3"
    other.write_bytes(b"")
    Path(f"{other}-wal").write_bytes(b"")  # an empty -wal holds nothing to keep: not named
    with pytest.raises(StoreDamaged) as e:
        backup(other, tmp_path / "b.sqlite3")
    assert e.value.problem == (
        "the file is empty (0 bytes), so it is no store; a new lab is only made where no file "
        "exists, since an emptied database would hand out ids its agents already hold"
    )
    assert not (tmp_path / "b.sqlite3").exists()


def test_another_sqlite_database_is_refused_by_name(tmp_path: Path) -> None:
    db = tmp_path / "x.sqlite3"
    conn = sqlite3.connect(db)
    for table in ("photos", "albums", "faces", "tags", "places", "people"):
        conn.execute(f"CREATE TABLE {table} (id INTEGER)")
    conn.commit()
    conn.close()
    five = "['albums', 'faces', 'people', 'photos', 'places']"  # the first five, by name
    with pytest.raises(StoreDamaged) as e:
        Store.open(db)
    assert e.value.path == db
    assert e.value.problem == (
        f"SQLite finds it damaged: it is an SQLite database of something else (tables {five}), "
        "not an ephe-lab store"
    )


def test_an_index_that_lost_its_rows_passes_the_quick_check_not_the_full_one(
    file_store: Store,
) -> None:
    """The check at every start is SQLite's quick_check; ``ephe-server check`` (and every
    backup) runs integrity_check, which also compares each index with its table."""
    store = file_store
    new_experiment(store, n=8)  # 8 rows the index misses: the refusal names the first 5
    store.close()
    raw = sqlite3.connect(store.path)
    raw.execute("PRAGMA writable_schema = ON")  # the index now claims other columns
    raw.execute(
        "UPDATE sqlite_master SET sql = 'CREATE INDEX samples_by_iteration ON samples "
        "(iteration, experiment_id, idx)' WHERE name = 'samples_by_iteration'"
    )
    raw.commit()
    raw.close()
    integrity.check(store.path)  # quick: sound
    Store.open(store.path).close()
    with pytest.raises(StoreDamaged) as e:
        integrity.check(store.path, "full")
    head, _, found = e.value.problem.partition(": ")
    assert head == "SQLite finds it damaged"
    assert found.split("; ") == [
        f"row {i} missing from index samples_by_iteration" for i in range(1, 6)
    ]


def test_stored_json_is_compact_and_refuses_nan() -> None:
    assert dumps({"eta": [1.5, 2.0], "k": None}) == '{"eta":[1.5,2.0],"k":null}'
    with pytest.raises(ValueError, match="not JSON compliant"):
        dumps([math.nan])


def test_an_empty_file_beside_a_wal_is_refused_and_its_wal_kept(
    file_store: Store, tmp_path: Path
) -> None:
    """SQLite deletes the -wal of a 0-byte database when it opens it: the check must refuse
    such a file without opening it, or the results in that -wal are gone."""
    store = file_store
    new_experiment(store)
    held = Path(f"{store.path}-wal").read_bytes()  # the store is open: its commits are here
    assert len(held) > 0
    db = tmp_path / "emptied.sqlite3"
    db.write_bytes(b"")
    wal = Path(f"{db}-wal")
    wal.write_bytes(held)
    with pytest.raises(StoreDamaged) as e:
        Store.open(db)
    assert e.value.problem.startswith("the file is empty (0 bytes), so it is no store")
    assert f"its -wal file, {len(held)} bytes, is left as it is" in e.value.problem
    assert wal.read_bytes() == held


def test_a_file_that_is_not_sqlite_says_how(tmp_path: Path) -> None:
    db = tmp_path / "s.sqlite3"
    for content in (b"x", b"not a database at all, though long enough"):
        db.write_bytes(content)
        with pytest.raises(StoreDamaged) as e:
            Store.open(db)
        assert e.value.problem == "the file is not an SQLite database (its header is wrong)"
    db.write_bytes(b"SQLite format 3\x00" + b"\xff" * 200)  # the right header, then garbage
    with pytest.raises(StoreDamaged) as e:
        Store.open(db)
    assert e.value.problem.startswith("SQLite cannot read it (")
    assert str(e.value).startswith(f"{db}: SQLite cannot read it (")


def test_a_new_store_makes_its_folders(tmp_path: Path) -> None:
    db = tmp_path / "labs" / "2026" / "s.sqlite3"
    Store.open(db).close()
    assert db.is_file()


def test_a_failed_write_leaves_the_connection_ready_for_the_next(store: Store) -> None:
    """The rollback really ends the transaction: the next write starts clean and commits alone
    (a rollback that failed silently would leave the failed write's rows to the next COMMIT)."""

    def note(tx: Any, reason: str) -> None:
        tx.conn.execute(
            "INSERT INTO rejected_results (sample_id, experiment_id, iteration, return, reason, "
            "received_at) VALUES (1, 1, 0, 1.0, ?, 0)",
            (reason,),
        )

    with pytest.raises(RuntimeError), store.write() as tx:
        note(tx, "failed")
        raise RuntimeError("boom")
    with store.write() as tx:
        note(tx, "next")
    with store.read() as r:
        rows = r.conn.execute("SELECT reason FROM rejected_results").fetchall()
    assert rows == [("next",)]


def test_a_write_of_columns_a_table_lacks_names_them(store: Store) -> None:
    with pytest.raises(KeyError) as e:
        EXPERIMENTS.insert({"name": "n", "colour": 1, "size": 2})
    assert e.value.args == ("experiments has no columns ['colour', 'size']",)
    without_seed = {k: v for k, v in SPEC.items() if k != "seed"}
    with pytest.raises(KeyError) as e, store.write() as tx:
        tx.insert_experiment({**without_seed, "colour": 1}, state={}, rng_state={}, now=1.0)
    assert e.value.args == ("experiment columns missing ['seed'], unknown ['colour']",)
