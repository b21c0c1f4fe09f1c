"""The PostgreSQL dialect's promises, each checked on a real server: what its name shows, the
durability a session and a transaction run at, the refusal of a database of something else,
the reconnection after the database went away, and the event link's frames, keys and
backoff."""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
from collections.abc import Iterator
from types import SimpleNamespace
from typing import Any

import psycopg
import pytest

from bench.postgres_cluster import PostgresCluster
from server.store import Store, StoreDamaged, connection, faults
from server.store.notify import (
    CHANNEL,
    MAX_PENDING,
    RECONNECT_S,
    RESYNC,
    Announcer,
    Joiner,
    Listener,
    Notice,
    frames,
)
from server.store.postgres import Postgres, is_url, placeholders
from tests.server.test_store_reads import SPEC


def _nothing(kind: str, data: dict[str, Any]) -> None:
    return None


def test_a_database_url_is_shown_without_its_password() -> None:
    assert str(Postgres("postgresql://lab:s3cret@db.lab:5432/ephe")) == (
        "postgresql://…@db.lab:5432/ephe"
    )
    assert str(Postgres("postgres://db.lab/ephe")) == "postgres://db.lab/ephe"
    assert is_url("postgresql://db/ephe") and is_url("postgres://db/ephe")
    assert not is_url("/var/lab/postgresql.sqlite3") and not is_url(None)


def test_question_marks_become_psycopg_placeholders_and_percent_signs_stay_literal() -> None:
    assert placeholders("SELECT 5 % 3 WHERE a = ? AND b = ?") == (
        "SELECT 5 %% 3 WHERE a = %s AND b = %s"
    )


def _level(conn: Any) -> str:
    return str(conn.execute("SHOW synchronous_commit").fetchone()[0])


@pytest.mark.parametrize(("synchronous", "session"), [("FULL", "on"), ("NORMAL", "off")])
def test_every_session_and_transaction_runs_at_the_stores_durability(
    postgres_cluster: PostgresCluster, synchronous: Any, session: str
) -> None:
    store = Store.open(postgres_cluster.new_database(), synchronous)
    try:
        writer = store._require_writer()
        assert _level(writer) == session
        with store.read() as r:
            assert _level(r.conn) == session
        levels = []
        for sync in (True, False):
            with store.group(sync=sync):
                levels.append(_level(writer))
        with store.write():
            levels.append(_level(writer))
        assert levels == [session, "off", session]
        assert _level(writer) == session  # SET LOCAL: the session's level is back
    finally:
        store.close()


def test_a_read_is_one_read_only_snapshot_and_a_session_opens_within_seconds(
    postgres_cluster: PostgresCluster,
) -> None:
    url = postgres_cluster.new_database()
    store = Store.open(url)
    try:
        with store.read() as r:
            names = ("transaction_isolation", "transaction_read_only")
            shown = [r.conn.execute(f"SHOW {name}").fetchone()[0] for name in names]
        assert shown == ["repeatable read", "on"]
        conn = store._require_writer()
        assert not conn.in_transaction  # autocommit: nothing open between transactions
        assert 0 < int(conn._conn.info.get_parameters()["connect_timeout"]) <= 10
    finally:
        store.close()
    default = Postgres(url).connect()
    try:
        assert _level(default) == "on"  # durable unless told otherwise
    finally:
        default.close()


def test_a_database_of_something_else_is_refused_naming_its_first_tables(
    postgres_cluster: PostgresCluster,
) -> None:
    url = postgres_cluster.new_database()
    with psycopg.connect(url, autocommit=True) as conn:
        for name in ("orders", "invoices", "clients", "stock", "prices", "archive"):
            conn.execute(f"CREATE TABLE {name} (id integer)")
    with pytest.raises(StoreDamaged) as refused:
        Store.open(url)
    tables = "['archive', 'clients', 'invoices', 'orders', 'prices']"
    where = str(Postgres(url))
    assert str(refused.value).startswith(
        f"{where}: it is a database of something else (tables {tables}), not an ephe-lab store"
    )


def _terminate(url: str, pid: int) -> None:
    with psycopg.connect(url, autocommit=True) as admin:
        # returns once that session is gone (PostgreSQL 14 and later)
        assert admin.execute("SELECT pg_terminate_backend(%s, 10000)", [pid]).fetchone()


def test_a_store_whose_sessions_were_ended_reconnects_at_its_next_transaction(
    postgres_cluster: PostgresCluster,
) -> None:
    url = postgres_cluster.new_database()
    store = Store.open(url, "NORMAL")
    try:
        with store.read() as r:
            reader = r.conn
        writer = store._require_writer()
        for conn in (writer, reader):
            _terminate(url, conn.backend_pid)
        with pytest.raises(faults.CommitFailed), store.write():
            pass  # its BEGIN meets the ended session: a failed commit, nothing recorded
        with store.write() as tx:  # the next one opens a new session, as it was set up
            tx.conn.execute("CREATE TABLE after_the_restart (id integer)")
            assert _level(tx.conn) == "off"
        with contextlib.suppress(psycopg.OperationalError), store.read():
            pass  # a read may meet the ended session once
        with store.read() as r:
            rows = r.conn.execute("SELECT count(*) FROM after_the_restart").fetchall()
            assert rows == [(0,)] and _level(r.conn) == "off"
    finally:
        store.close()


def test_frames_split_at_their_first_four_spaces_keep_every_space_of_their_text() -> None:
    spaced = {"reason": "a b  c d e", "at": " lead"}
    (one,) = frames("b", 1, [Notice("k", spaced, _nothing)])
    assert Joiner("a").add(one) == [("k", spaced)]
    # the second frame starts with a space of the text
    cut = {"t": "y" * (7000 - len('[["k",{"t":"')) + " z  z"}
    sent = frames("b", 2, [Notice("k", cut, _nothing)])
    assert sent[1].split(" ", 4)[4].startswith(" z")
    joiner = Joiner("a")
    assert [e for f in sent for e in joiner.add(f)] == [("k", cut)]


def test_a_message_with_a_gap_is_never_delivered_even_when_its_frames_come_later() -> None:
    sent = frames("b", 1, [Notice("k", {"x": "y" * 3 * 7000}, _nothing)])
    joiner = Joiner("a")
    assert [joiner.add(f) for f in (sent[0], sent[2], sent[1], sent[2], sent[3])] == [[]] * 5


def test_a_transactions_events_travel_as_numbered_frames_of_compact_json() -> None:
    one = Notice("result", {"experiment_id": 2, "sample_id": 9}, _nothing)
    assert frames("ab12", 7, [one]) == ['ab12 7 0 1 [["result",{"experiment_id":2,"sample_id":9}]]']
    text = "x" * 7000  # with the JSON around it, more than one frame
    sent = frames("ab12", 8, [Notice("k", {"t": text}, _nothing)])
    assert [f.split(" ", 4)[:4] for f in sent] == [["ab12", "8", "0", "2"], ["ab12", "8", "1", "2"]]
    assert "".join(f.split(" ", 4)[4] for f in sent) == '[["k",{"t":"' + text + '"}]]'


class _Recording:
    def __init__(self) -> None:
        self.sent: list[tuple[str, list[str]]] = []

    def execute(self, sql: str, parameters: Any = (), /) -> None:
        self.sent.append((sql, list(parameters)))


def test_the_announcer_sends_each_transactions_notices_under_a_new_key() -> None:
    conn = _Recording()
    announcer = Announcer("ab12")
    big = Notice("update", {"eta": "e" * 7000}, _nothing)
    announcer.send(conn, [lambda: None])  # type: ignore[arg-type]
    assert conn.sent == []  # a hook that is not an event: nothing to send
    announcer.send(conn, [Notice("result", {"n": 1}, _nothing), lambda: None])  # type: ignore[arg-type]
    announcer.send(conn, [big])  # type: ignore[arg-type]
    (sql1, params1), (sql2, params2) = conn.sent
    assert sql1 == "SELECT pg_notify(?, ?)"
    assert params1 == [CHANNEL, 'ab12 1 0 1 [["result",{"n":1}]]']
    assert sql2 == "SELECT pg_notify(?, ?), pg_notify(?, ?)"
    assert params2[0::2] == [CHANNEL, CHANNEL]
    assert params2[1::2] == frames("ab12", 2, [big])


def test_incomplete_messages_are_kept_up_to_their_bound_and_then_dropped() -> None:
    def two_frames(key: int) -> list[str]:
        return frames("b", key, [Notice("k", {"key": key, "t": "y" * 7000}, _nothing)])

    joiner = Joiner("a")
    for key in range(1, MAX_PENDING + 1):
        assert joiner.add(two_frames(key)[0]) == []
    assert joiner.add(two_frames(1)[1]) == [("k", {"key": 1, "t": "y" * 7000})]
    for key in range(MAX_PENDING + 1, MAX_PENDING + 3):
        assert joiner.add(two_frames(key)[0]) == []
    # one more than the bound was pending: all of them were dropped, a new one still joins
    assert joiner.add(two_frames(2)[1]) == []
    assert joiner.add(two_frames(MAX_PENDING + 2)[1]) == []
    first, second = two_frames(MAX_PENDING + 3)
    assert joiner.add(first) == [] and joiner.add(second) != []
    assert [e for f in two_frames(5) for e in Joiner("b").add(f)] == []  # its own


class _Link:
    """A listening session: it delivers ``payloads``, then fails if ``lost``, else idles."""

    def __init__(self, payloads: list[str], lost: bool, idle: threading.Event) -> None:
        self.payloads, self.lost, self.idle = payloads, lost, idle
        self.statements: list[str] = []

    def __enter__(self) -> _Link:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def execute(self, sql: str) -> None:
        self.statements.append(sql)

    def notifies(self, timeout: float) -> Iterator[SimpleNamespace]:
        while self.payloads:
            yield SimpleNamespace(payload=self.payloads.pop(0))
        if self.lost:
            raise psycopg.OperationalError("the link was cut")
        self.idle.wait(timeout)


class _Waits(threading.Event):
    """The listener's stop event: records each backoff and does not wait it out."""

    def __init__(self) -> None:
        super().__init__()
        self.waits: list[float] = []

    def wait(self, timeout: float | None = None) -> bool:
        self.waits.append(float(timeout or 0))
        return self.is_set()


def test_the_listener_backs_off_listens_again_and_resets_after_each_lost_link(
    caplog: pytest.LogCaptureFixture,
) -> None:
    idle = threading.Event()
    good = 'b 1 0 1 [["result",{"n":1}]]'
    own = 'a 1 0 1 [["result",{"own":1}]]'  # this replica's own: published here already
    links = [
        _Link(["garbage", own, good], lost=True, idle=idle),
        _Link([], lost=True, idle=idle),
        _Link([good], lost=False, idle=idle),
    ]
    attempts: list[str] = []

    def connect() -> _Link:
        attempts.append("connect")
        if len(attempts) <= 3 or len(attempts) == 5:
            raise psycopg.OperationalError("refused")
        return links.pop(0)

    got: queue.SimpleQueue[tuple[str, dict[str, Any]]] = queue.SimpleQueue()
    listener = Listener("postgresql://db/ephe", "a", lambda k, d: got.put((k, d)), connect)
    listener._stop = stop = _Waits()
    with caplog.at_level(logging.WARNING, logger="ephe.events"):
        listener.start()
        try:
            assert got.get(timeout=10) == ("result", {"n": 1})  # the garbage and its own skipped
            # no reset at the first LISTEN; one each time a lost link is back
            assert got.get(timeout=10) == ("reset", RESYNC)
            assert got.get(timeout=10) == ("reset", RESYNC)
            assert got.get(timeout=10) == ("result", {"n": 1})
            assert listener.reconnects == 2 and got.empty()
        finally:
            idle.set()
            listener.close()
    first = RECONNECT_S[0]  # doubled after each failure, the first again once listening
    assert stop.waits == [first, 2 * first, 4 * first, first, 2 * first, first]
    assert listener.listening.is_set() and listener.application_name == "ephe-listen-a"
    said = [r.getMessage() for r in caplog.records if r.name == "ephe.events"]
    assert said.count("the event link to PostgreSQL failed (refused); reconnecting") == 4
    assert said.count("the event link to PostgreSQL failed (the link was cut); reconnecting") == 2
    assert said.count("the event link to PostgreSQL is back; subscribers re-read") == 2
    unread = "an event from another replica could not be read: not enough values to unpack"
    assert [m for m in said if m.startswith(unread)] and len(said) == 9


def test_the_listener_resets_at_its_first_listen_when_the_server_served_without_it() -> None:
    idle = threading.Event()
    link = _Link([], lost=False, idle=idle)
    got: queue.SimpleQueue[tuple[str, dict[str, Any]]] = queue.SimpleQueue()
    listener = Listener("postgresql://db/ephe", "a", lambda k, d: got.put((k, d)), lambda: link)
    listener.owed_reset = True
    listener.start()
    try:
        assert got.get(timeout=10) == ("reset", RESYNC)
    finally:
        idle.set()
        listener.close()
    assert link.statements == [f"LISTEN {CHANNEL}"] and listener.reconnects == 1


def test_the_listening_session_is_named_notices_a_silent_cut_and_stops_within_a_poll(
    postgres_cluster: PostgresCluster,
) -> None:
    url = postgres_cluster.new_database()
    listener = Listener(url, "ab12", _nothing)
    with listener._open() as conn:
        assert conn.autocommit
        params = conn.info.get_parameters()
        assert conn.execute("SHOW application_name").fetchone() == ("ephe-listen-ab12",)
    assert params["keepalives"] == "1"
    idle, interval, count = (int(params[k]) for k in ("keepalives_idle", "keepalives_interval",
                                                     "keepalives_count"))  # fmt: skip
    assert idle + interval * count <= 60 and count >= 3
    assert 0 < int(params["connect_timeout"]) <= 10
    running = Listener(url, "ab12", _nothing).start()
    # a thread an operator can tell apart, which never keeps the process from exiting
    assert running._thread.name == "ephe-listen" and running._thread.daemon
    assert running.listening.wait(10)
    running.close()  # it stops within a poll, not at the next notification
    assert not running._thread.is_alive()


def test_a_server_that_serves_before_its_link_is_up_resets_its_subscribers_once_it_is(
    postgres_cluster: PostgresCluster, monkeypatch: pytest.MonkeyPatch
) -> None:
    store = Store.open(postgres_cluster.new_database())
    served = threading.Event()
    real_open = Listener._open
    tries: list[int] = []

    def late_open(self: Listener) -> Any:
        tries.append(1)
        if len(tries) == 1:  # the first try fails once the server serves without the link
            served.wait(10)
            raise psycopg.OperationalError("not yet")
        return real_open(self)

    monkeypatch.setattr(Listener, "_open", late_open)
    monkeypatch.setattr(connection, "LISTEN_TIMEOUT_S", 0.0)
    got: queue.SimpleQueue[tuple[str, dict[str, Any]]] = queue.SimpleQueue()
    stop = store.listen(lambda k, d: got.put((k, d)))
    served.set()
    try:
        assert got.get(timeout=10) == ("reset", RESYNC)
    finally:
        stop()
        store.close()


def test_a_lease_skips_the_samples_another_replica_is_leasing_and_never_waits(
    postgres_cluster: PostgresCluster,
) -> None:
    url = postgres_cluster.new_database()
    a, b = Store.open(url), Store.open(url)
    try:
        with a.write() as tx:
            eid = tx.insert_experiment(SPEC, state={}, rng_state={}, now=1.0)
            tx.insert_samples(eid, 0, [[0.0], [1.0], [2.0]])
        # a wait here would be for A's transaction, which this thread holds open: fail instead
        b._require_writer().execute("SET lock_timeout = '2s'")
        with a.write() as tx:
            first = tx.lease(eid, 0, 2, "a", now=2.0, expires_at=20.0)
            with b.write() as other:
                second = other.lease(eid, 0, 2, "b", now=2.0, expires_at=20.0)
        assert [s.idx for s in first] == [0, 1] and [s.idx for s in second] == [2]
    finally:
        a.close()
        b.close()
