"""The store: migrations with their own record, transactions that commit or roll back whole."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from server.store import Store
from server.store import schema as store_module


def test_migrations_are_recorded_and_applied_once(tmp_path: Path) -> None:
    db = tmp_path / "s.sqlite3"
    s = Store.open(db)
    assert s.schema_version() == store_module.MIGRATIONS[-1][0]
    assert s.migrate() == []  # nothing left to apply
    s.close()
    again = Store.open(db)
    assert again.migrate() == []
    rows = sqlite3.connect(db).execute("SELECT version, name FROM schema_migrations").fetchall()
    assert [v for v, _ in rows] == [m[0] for m in store_module.MIGRATIONS]
    assert sqlite3.connect(db).execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    again.close()


def test_a_failing_migration_leaves_the_file_at_the_previous_version(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    db = tmp_path / "s.sqlite3"
    Store.open(db).close()
    latest = store_module.MIGRATIONS[-1][0]
    broken = (
        *store_module.MIGRATIONS,
        (99, "broken", "CREATE TABLE half_done (x INTEGER); INSERT INTO no_such_table VALUES (1)"),
    )
    monkeypatch.setattr(store_module, "MIGRATIONS", broken)
    with pytest.raises(sqlite3.OperationalError):
        Store.open(db)
    conn = sqlite3.connect(db)
    tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    assert "half_done" not in tables
    assert conn.execute("SELECT MAX(version) FROM schema_migrations").fetchone()[0] == latest


def test_a_failed_write_rolls_back_whole(tmp_path: Path) -> None:
    s = Store.open(tmp_path / "s.sqlite3")
    with pytest.raises(RuntimeError), s.write() as tx:
        tx.conn.execute(
            "INSERT INTO rejected_results (sample_id, experiment_id, iteration, return, reason, "
            "received_at) VALUES (1, 1, 0, 1.0, 'x', 0)"
        )
        raise RuntimeError("boom")
    with s.read() as r:
        assert r.conn.execute("SELECT COUNT(*) FROM rejected_results").fetchone()[0] == 0
    s.close()


def test_records_round_trip_through_their_derived_columns(tmp_path: Path) -> None:
    """Each record's columns are derived from its dataclass: what is written is read back."""
    from dataclasses import fields

    from server.learner import ExperimentSpec
    from server.store import EXPERIMENT_SPEC_COLUMNS, UpdateRow

    # the learner's request is the experiment's creation columns, by the same names
    assert tuple(f.name for f in fields(ExperimentSpec)) == EXPERIMENT_SPEC_COLUMNS
    s = Store.open(tmp_path / "s.sqlite3")
    spec = {
        "name": "n",
        "task": "t",
        "method": "ephe",
        "param_names": ["a"],
        "eta0": [0.5],
        "sigma0": [2.0],
        "n_per_iteration": 3,
        "options": {"k": 1},
        "max_iterations": None,
        "seed": 9,
        "bounds": {"lower": [None], "upper": [1.0], "mode": "clip"},
        "lease_seconds": 4.0,
        "episodes_per_theta": 1,
        "tags": ["a", "b:2"],
        "note": "n",
    }
    update = UpdateRow(1, 0, (1.0, 2.0), 1.5, 0.7, 0.5, 1, None, (0.1,), (0.2,), (0, 1), None, 3)
    with s.write() as tx:
        eid = tx.insert_experiment(spec, state={"eta": [0]}, rng_state={}, now=7.0)
        tx.insert_samples(eid, 0, [[0.25]])
        tx.insert_update(update)
    with pytest.raises(KeyError, match="unknown"), s.write() as tx:
        tx.insert_experiment({**spec, "colour": 1}, state={}, rng_state={}, now=7.0)
    with s.read() as r:
        row = r.experiment(eid)
        assert row is not None
        assert {k: row.fields()[k] for k in spec} == spec
        assert (row.status, row.iteration, row.created_at) == ("running", 0, 7.0)
        sample = r.samples(eid, 0)[0]
        assert (sample.theta, sample.ret, sample.completed_iteration) == ((0.25,), None, False)
        assert r.updates(eid) == [update]
    s.close()


def test_experiments_made_before_multi_start_read_one_episode_per_theta(tmp_path: Path) -> None:
    """Migration 3 on a file of schema 2 holding an experiment: it runs one episode per θ."""
    db = tmp_path / "v2.sqlite3"
    conn = sqlite3.connect(db)
    conn.execute(
        "CREATE TABLE schema_migrations (version INTEGER PRIMARY KEY, name TEXT NOT NULL, "
        "applied_at REAL NOT NULL)"
    )
    for version, name, sql in store_module.MIGRATIONS[:2]:
        conn.executescript(sql)
        conn.execute("INSERT INTO schema_migrations VALUES (?, ?, 0)", (version, name))
    conn.execute(
        "INSERT INTO experiments (name, task, method, param_names, eta0, sigma0, "
        "n_per_iteration, options, seed, lease_seconds, status, iteration, state, rng_state, "
        "created_at, updated_at) VALUES ('old', 'cartpole', 'ephe-ab-mean', '[\"a\"]', '[0]', "
        "'[1]', 2, '{}', 1, 60, 'running', 0, '{}', '{}', 0, 0)"
    )
    conn.commit()
    conn.close()
    s = Store.open(db)
    with s.read() as r:
        row = r.experiment(1)
    assert row is not None and row.episodes_per_theta == 1
    # migration 4: an experiment made before labels has none and is not archived
    assert (row.tags, row.note, row.archived_at) == ((), "", None)
    s.close()
