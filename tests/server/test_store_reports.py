"""The store's reports, called directly on either store: who holds leases now, an export's
pages of samples, the results refused since a time, and the events relayed to other replicas
(worked out by hand)."""

from __future__ import annotations

import json
import logging
import threading
from pathlib import Path
from typing import Any

import pytest

from server.store import Store
from server.store.dialect import Dialect
from tests.server.test_store_reads import answer, new_experiment

STORES = ("sqlite", "postgresql")


def test_live_leases_name_each_agent_with_its_samples_and_latest_expiry(store: Store) -> None:
    eid, ids = new_experiment(store, n=5)
    with store.write() as tx:
        tx.lease(eid, 0, 2, "b", now=10.0, expires_at=20.0)
        tx.lease(eid, 0, 1, "a", now=11.0, expires_at=15.0)
        tx.lease(eid, 0, 1, "a", now=12.0, expires_at=25.0)
        tx.lease(eid, 0, 1, "c", now=12.0, expires_at=14.0)
    answer(store, ids[0], 1.0, now=13.0, agent="b")  # an answered sample holds no lease
    with store.read() as r:
        assert r.live_leases(eid, now=14.0) == [("a", 2, 25.0), ("b", 1, 20.0)]  # c's ended
        assert r.live_leases(eid, now=20.0) == [("a", 1, 25.0)]
        assert r.live_leases(eid + 1, now=0.0) == []


def test_an_export_pages_samples_in_iteration_and_index_order(store: Store) -> None:
    eid, first = new_experiment(store, n=3)
    _, _ = new_experiment(store, n=2)  # another experiment's samples are never in it
    with store.write() as tx:
        tx.insert_samples(eid, 1, [[5.0], [6.0]])
    answer(store, first[1], 2.5, now=3.0, metrics={"steps": 7}, trajectory='{"t": [0]}')

    def page(after: tuple[int, int], limit: int) -> list[Any]:
        with store.read() as r:
            rows = r.export_samples(eid, after, limit)
        return [(s.iteration, s.idx, s.ret, m, t) for s, m, t in rows]

    everything = page((-1, -1), -1)
    assert [(i, j) for i, j, *_ in everything] == [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1)]
    assert everything[0] == (0, 0, None, None, False)
    assert everything[1][:3] == (0, 1, 2.5) and everything[1][4] is True
    assert json.loads(everything[1][3]) == {"steps": 7}
    assert page((0, 1), 2) == [everything[2], everything[3]]
    assert page((0, 2), -1) == everything[3:]
    assert page((1, 1), -1) == [] and page((-1, -1), 0) == []


def test_a_sample_gone_meanwhile_is_none_under_its_lock(store: Store) -> None:
    eid, ids = new_experiment(store, n=1)
    with store.write() as tx:
        assert tx.lock_sample(ids[0]) is not None
        assert tx.lock_sample(ids[0] + 100) is None
        assert tx.lock_experiment(eid + 100) is None


def test_refused_results_since_a_time_come_oldest_first(store: Store) -> None:
    eid, _ = new_experiment(store, n=2)
    other, _ = new_experiment(store, n=1)
    with store.read() as r:
        samples = r.samples(eid, 0) + r.samples(other, 0)
    with store.write() as tx:
        for sample, at in zip(samples, (5.0, 7.0, 6.0), strict=True):
            tx.reject(sample=sample, agent="a", ret=at, reason="late", metrics=None, now=at)
    with store.read() as r:
        assert [x.received_at for x in r.rejected_after(eid, 4.0)] == [5.0, 7.0]
        assert [x.received_at for x in r.rejected_after(eid, 5.0)] == [7.0]  # after, not at
        assert [x.sample_id for x in r.rejected_after(other, 0.0)] == [samples[2].id]


def test_a_relay_reaches_no_one_on_sqlite_and_a_failed_one_is_only_logged(
    store: Store, store_kind: str, caplog: pytest.LogCaptureFixture
) -> None:
    assert str(Dialect(Path("/var/lab/ephe.sqlite3"))) == "/var/lab/ephe.sqlite3"
    store.relay("telemetry", {"experiment_id": 1, "pose": [0.0]})  # nothing to relay to, or sent
    store._reader().close()  # a relay that fails (a closed session) is logged, never raised
    with caplog.at_level(logging.WARNING, logger="ephe.store"):
        store.relay("telemetry", {"experiment_id": 1, "pose": [0.5]})
    said = [r.getMessage() for r in caplog.records if r.name == "ephe.store"]
    if store_kind == "sqlite":
        assert said == []
    else:
        (line,) = said
        assert (
            line == "the telemetry event did not reach the other replicas: the connection is closed"
        )


def test_each_thread_reads_on_one_connection_of_its_own(store: Store) -> None:
    with store.read() as r:
        first = r.conn
    with store.read() as r:
        assert r.conn is first
    seen: list[Any] = []
    worker = threading.Thread(target=lambda: seen.append(store._reader()))
    worker.start()
    worker.join(10)
    assert seen and seen[0] is not first
    assert len(store._readers) == 2  # each closed with the store


def test_a_store_opened_at_normal_commits_without_a_sync_on_every_connection(
    store_location: str, store_kind: str
) -> None:
    store = Store.open(store_location, "NORMAL")
    show = "SHOW synchronous_commit" if store_kind == "postgresql" else "PRAGMA synchronous"
    try:
        with store.read() as r:
            reader = r.conn.execute(show).fetchone()[0]
        with store.group(sync=True) as _:
            writer = store._require_writer().execute(show).fetchone()[0]
    finally:
        store.close()
    assert [reader, writer] == (["off", "off"] if store_kind == "postgresql" else [1, 1])
