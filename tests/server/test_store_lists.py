"""The store's lists, labels, deletions, remembered answers and lock clauses, called directly on
either store: what ``GET /api/experiments``, ``PATCH``, ``DELETE`` and an ``Idempotency-Key``
rely on, checked against values worked out by hand."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from server.store import Store
from server.store.dialect import Dialect
from server.store.listing import ExperimentFilter
from server.store.lock_order import LockOrder
from server.store.postgres import Postgres
from server.store.rows import IdempotencyRow
from tests.server.test_store_reads import SPEC

STORES = ("sqlite", "postgresql")


def _make(store: Store, name: str, **labels: Any) -> int:
    with store.write() as tx:
        eid = tx.insert_experiment(
            {**SPEC, "name": name, **labels}, state={}, rng_state={}, now=1.0
        )
        tx.insert_samples(eid, 0, [[0.0], [1.0]])
    return eid


def _ids(store: Store, where: ExperimentFilter, after: int = 0, limit: int = -1) -> Any:
    with store.read() as r:
        page, total = r.experiment_page(where, after, limit)
    return [e.id for e in page], total


def test_every_filter_must_hold_and_pages_follow_the_id(store: Store) -> None:
    a = _make(store, "Swing up", tags=["pend", "v1"], task="pendulum")
    b = _make(store, "cart", tags=["v1"], note="a long SWING", task="cartpole")
    c = _make(store, "other", method="pgpe", task="cartpole")
    d = _make(store, "gone", tags=["v1"])
    with store.write() as tx:
        tx.set_status(c, "paused", now=2.0)
        tx.set_archived(d, 5.0, now=5.0)
    assert _ids(store, ExperimentFilter()) == ([a, b, c], 3)
    assert _ids(store, ExperimentFilter(archived="only")) == ([d], 1)
    assert _ids(store, ExperimentFilter(archived="include")) == ([a, b, c, d], 4)
    assert _ids(store, ExperimentFilter(task="cartpole")) == ([b, c], 2)
    assert _ids(store, ExperimentFilter(method="pgpe")) == ([c], 1)
    assert _ids(store, ExperimentFilter(status="paused")) == ([c], 1)
    assert _ids(store, ExperimentFilter(status="running", task="cartpole")) == ([b], 1)
    assert _ids(store, ExperimentFilter(tags=("v1",))) == ([a, b], 2)
    assert _ids(store, ExperimentFilter(tags=("v1", "pend"))) == ([a], 1)
    assert _ids(store, ExperimentFilter(tags=("v",))) == ([], 0)  # a tag matches whole
    assert _ids(store, ExperimentFilter(q="Swing")) == ([a, b], 2)  # the name or the note
    assert _ids(store, ExperimentFilter(q="LONG")) == ([b], 1)
    assert _ids(store, ExperimentFilter(q="swing", task="pendulum", tags=("v1",))) == ([a], 1)
    with store.read() as r:  # from the start, unbounded, unless told otherwise
        assert [e.id for e in r.experiment_page(ExperimentFilter())[0]] == [a, b, c]
    # a page: after a cursor, at most limit, and the total of all that pass
    assert _ids(store, ExperimentFilter(archived="include"), after=a, limit=2) == ([b, c], 4)
    assert _ids(store, ExperimentFilter(archived="include"), after=c, limit=0) == ([], 4)


def test_labels_change_only_what_is_given_and_nothing_unknown(store: Store) -> None:
    eid = _make(store, "first", tags=["a"], note="n")
    with store.write() as tx:
        tx.set_labels(eid, {"tags": ["b", "c"]}, now=3.0)
        tx.set_labels(eid, {}, now=9.0)  # nothing to change: not even the time
    with pytest.raises(KeyError, match=r"not labels: \['status'\]"), store.write() as tx:
        tx.set_labels(eid, {"status": "done", "note": "x"}, now=4.0)
    with store.read() as r:
        row = r.experiment(eid)
    assert row is not None
    assert (row.name, row.tags, row.note, row.updated_at) == ("first", ("b", "c"), "n", 3.0)
    with store.write() as tx:
        tx.set_labels(eid, {"name": "second", "note": ""}, now=6.0)
        tx.set_archived(eid, None, now=7.0)
    with store.read() as r:
        row = r.experiment(eid)
    assert row is not None
    assert (row.name, row.note, row.archived_at, row.updated_at) == ("second", "", None, 7.0)


def test_a_deletion_removes_every_row_of_its_experiment_and_counts_them(store: Store) -> None:
    keep, gone = _make(store, "keep"), _make(store, "gone")
    with store.read() as r:
        samples = r.samples(gone, 0)
    with store.write() as tx:
        for sample in samples:
            tx.reject(sample=sample, agent="a", ret=1.0, reason="late", metrics=None, now=2.0)
    with store.write() as tx:
        removed = tx.delete_experiment(gone)
    assert removed == {"rejected_results": 2, "updates": 0, "samples": 2, "experiments": 1}
    with store.read() as r:
        assert r.experiment(gone) is None and r.experiment(keep) is not None
        assert len(r.samples(keep, 0)) == 2 and r.samples(gone, 0) == []


def _answer(key: str, at: float, status: int = 200) -> IdempotencyRow:
    return IdempotencyRow(key, "POST /x", "f" + key, status, '{"ok":true}', at)


def test_a_remembered_answer_is_found_until_it_expires_and_pruned_after(store: Store) -> None:
    with store.write() as tx:
        tx.record_answer(_answer("k1", 10.0))
        tx.record_answer(_answer("k2", 20.0))
        tx.record_answer(_answer("k1", 30.0, status=201))  # an expired record is replaced
    with store.read() as r:
        assert r.idempotent_answer("k1", since=30.0) == _answer("k1", 30.0, status=201)
        assert r.idempotent_answer("k1", since=30.5) is None
        assert r.idempotent_answer("k3", since=0.0) is None
    with store.write() as tx:
        assert tx.prune_answers(before=20.0) == 0  # at 20 exactly: still kept
        assert tx.prune_answers(before=25.0) == 1
    with store.read() as r:
        assert r.idempotent_answer("k2", since=0.0) is None
        assert r.idempotent_answer("k1", since=0.0) is not None


def test_lock_clauses_wait_only_upwards_and_never_for_a_sample() -> None:
    order = LockOrder(Postgres("postgresql://db/ephe"))
    assert order.row_locks
    assert order.experiment(2) == " FOR UPDATE"
    assert order.experiment(1) == " FOR UPDATE NOWAIT"  # below one it holds
    assert order.experiment(2) == " FOR UPDATE NOWAIT"  # held already: at once
    assert order.experiment(5) == " FOR UPDATE" and order.highest == 5
    assert order.sample() == " FOR NO KEY UPDATE NOWAIT"
    assert LockOrder(Postgres("postgresql://db/ephe")).experiment(1) == " FOR UPDATE"  # ids from 1
    patient = LockOrder(Postgres("postgresql://db/ephe"), patient=True)
    assert [patient.experiment(i) for i in (3, 1)] == [" FOR UPDATE", " FOR UPDATE"]
    assert patient.sample() == " FOR NO KEY UPDATE"
    for none in (LockOrder(None), LockOrder(Dialect(Path("x")))):
        assert not none.row_locks
        assert (none.experiment(1), none.experiment(0), none.sample()) == ("", "", "")
