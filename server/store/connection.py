"""The store: one database, one write connection, explicit transactions and savepoints.

Concurrency follows SQLite's grain: one write connection per server, guarded by a lock, and every
write is a ``BEGIN IMMEDIATE`` transaction so it takes the write lock up front instead of failing
half-way. Reads use their own connections, one per thread (WAL mode lets them run beside the
writer). On PostgreSQL (:mod:`server.store.postgres`) the same holds within one server; across
replicas the writes lock the rows they decide on (:mod:`server.store.dialect`).
"""

from __future__ import annotations

import logging
import secrets
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from server.store import faults, notify, schema
from server.store.dialect import Dialect, Durability
from server.store.faults import Connection
from server.store.lock_order import LockOrder
from server.store.postgres import Postgres, is_url
from server.store.reads import Reader
from server.store.writes import Writer

log = logging.getLogger("ephe.store")

#: how long a start waits for the event link to the other replicas (then it goes on: the
#: listener keeps trying, and events are a view of the store, which is complete without them)
LISTEN_TIMEOUT_S = 10.0


def dialect_for(location: Path | str, synchronous: Durability = "FULL") -> Dialect:
    """PostgreSQL for a ``postgresql://`` URL, else SQLite for a file path."""
    if is_url(location):
        return Postgres(str(location), synchronous)
    return Dialect(Path(location), synchronous)


class Store:
    """One database. Open it with :meth:`open`; close it with :meth:`close`."""

    def __init__(self, location: Path | str, synchronous: Durability = "FULL") -> None:
        self.dialect = dialect_for(location, synchronous)
        self.path = location
        self._synchronous: Durability = synchronous
        self._current_sync: str = synchronous
        self._write_lock = threading.Lock()
        self._writer: Connection | None = None
        self._local = threading.local()
        self._readers: list[Connection] = []
        self._readers_lock = threading.Lock()
        #: this file's identity, made when it was created (see ``schema.MIGRATIONS``)
        self.store_id = ""
        #: this server's name among the replicas of one database (their events' origin)
        self.replica = secrets.token_hex(6)
        self._announcer = notify.Announcer(self.replica) if self.dialect.row_locks else None

    @classmethod
    def open(cls, location: Path | str, synchronous: Durability = "FULL") -> Store:
        """Open (or create) the store at ``location`` (a file, or a ``postgresql://`` URL);
        raise ``StoreDamaged`` for a damaged file."""
        store = cls(location, synchronous)
        store.dialect.check()
        store._writer = store.dialect.connect()
        store.migrate()
        with store.read() as r:
            store.store_id = r.store_id()
        return store

    def close(self) -> None:
        with self._write_lock:
            if self._writer is not None:
                self._writer.close()
                self._writer = None
        with self._readers_lock:
            for conn in self._readers:
                conn.close()
            self._readers.clear()
        self._local = threading.local()

    def migrate(self) -> list[int]:
        """Apply the migrations this file lacks, each with its record; return their versions."""
        with self._write_lock:
            return schema.apply_migrations(self._require_writer(), schema.MIGRATIONS, self.dialect)

    def schema_version(self) -> int:
        with self.read() as r:
            row = r.conn.execute("SELECT MAX(version) FROM schema_migrations").fetchone()
            return int(row[0] or 0)

    def _require_writer(self) -> Connection:
        if self._writer is None:
            raise RuntimeError("the store is closed")
        return self._writer

    def _begin(self, conn: Connection, level: Durability) -> None:
        """Start a write transaction whose commit is durable at ``level``."""
        self._current_sync = self.dialect.set_durability(conn, level, self._current_sync)
        conn.execute(self.dialect.begin_write)
        self.dialect.in_transaction_durability(conn, level)

    @contextmanager
    def write(self) -> Iterator[Writer]:
        """One ``BEGIN IMMEDIATE`` transaction: committed on success, rolled back on error.

        Inside :meth:`group` (on the group's thread) it is a savepoint of the group's
        transaction instead: an error rolls back this write only, and nothing is durable until
        the group commits. The write's commit-time hooks run once it is durable, never for a
        write rolled back or a commit that failed.
        """
        if getattr(self._local, "stack", None):
            with self.savepoint() as collected:
                yield Writer(self._require_writer(), collected, self.dialect, self._local.locks)
            return
        hooks: list[Callable[[], None]] = []
        with self._write_lock, faults.translated():
            conn = self._require_writer()
            self._begin(conn, self._synchronous)
            try:
                # alone, it may wait for each lock (PostgreSQL's deadlock detection backs it)
                yield Writer(conn, hooks, self.dialect, LockOrder(self.dialect, patient=True))
                self._announce(conn, hooks)
                faults.commit(conn)
            except BaseException:
                faults.rollback(conn)
                raise
        for hook in hooks:
            hook()

    @contextmanager
    def savepoint(self) -> Iterator[list[Callable[[], None]]]:
        """A savepoint of the current group (on its thread): the writes made inside roll back
        together on error, and their hooks go to the enclosing savepoint or group only if
        they do not. Yields the list the writes' hooks collect in."""
        stack: list[list[Callable[[], None]]] | None = getattr(self._local, "stack", None)
        if not stack:
            raise RuntimeError("a savepoint needs an open group on this thread")
        conn = self._require_writer()
        if not conn.in_transaction:
            # SQLite rolled the whole group back (it may, on a full disk or an I/O error):
            # writing on would commit outside the group, in autocommit.
            raise self._aborted()
        name = f"w{len(stack)}"
        hooks: list[Callable[[], None]] = []
        with faults.translated():
            conn.execute(f"SAVEPOINT {name}")
            stack.append(hooks)
            try:
                yield hooks
            except BaseException as e:
                stack.pop()
                if conn.in_transaction:
                    conn.execute(f"ROLLBACK TO {name}")
                    conn.execute(f"RELEASE {name}")
                elif self._local.abort is None:
                    self._local.abort = faults.as_fault(e)
                raise
            stack.pop()
            conn.execute(f"RELEASE {name}")
        stack[-1].extend(hooks)

    def _announce(self, conn: Connection, hooks: list[Callable[[], None]]) -> None:
        """Send the events of the writes about to commit to the other replicas, in the same
        transaction (PostgreSQL delivers them only if it commits)."""
        if self._announcer is not None:
            self._announcer.send(conn, hooks)

    def listen(self, publish: notify.Publish) -> Callable[[], None]:
        """Publish the other replicas' events with ``publish`` until the returned function is
        called (nothing to listen to on SQLite: one server owns the file)."""
        if not isinstance(self.dialect, Postgres):
            return lambda: None
        listener = notify.Listener(self.dialect.url, self.replica, publish).start()
        # Serve only once listening: what another replica commits after this server answers
        # its first request reaches this server's subscribers.
        if not listener.listening.wait(LISTEN_TIMEOUT_S):
            listener.owed_reset = True  # serving without the link: its first LISTEN resets
        return listener.close

    def _aborted(self) -> faults.StoreFault:
        """The error of a group that SQLite rolled back: what made it do so, when known."""
        cause: faults.StoreFault | None = getattr(self._local, "abort", None)
        return cause or faults.GroupAborted("the group's transaction was rolled back by SQLite")

    @contextmanager
    def group(
        self, *, sync: bool = True, run_hooks: bool = True, patient: bool = False
    ) -> Iterator[list[Callable[[], None]]]:
        """Group commit: the :meth:`write` calls made inside share one transaction and one sync.

        With ``sync=False`` the commit skips the disk sync (``synchronous=NORMAL``): it survives a
        crash of this process (the WAL is in the OS's cache) but not of the machine. The next
        synced commit makes it durable too, since the WAL is written in order. The commit-time
        hooks of the writes (events to publish) run after the group commits; with
        ``run_hooks=False`` they are left in the yielded list for the caller to run. If the
        commit fails, the list is emptied and the error raised: nothing of the group happened.
        Its writes lock rows in the order of :mod:`server.store.lock_order` (a lock out of it
        fails rather than waits), or, ``patient``, wait for every lock.
        """
        hooks: list[Callable[[], None]] = []
        with self._write_lock, faults.translated():
            conn = self._require_writer()
            self._begin(conn, self._synchronous if sync else "NORMAL")
            self._local.stack = [hooks]
            self._local.abort = None
            self._local.locks = LockOrder(self.dialect, patient=patient)
            try:
                yield hooks
                if not conn.in_transaction:
                    raise self._aborted()
                self._announce(conn, hooks)
                faults.commit(conn)
            except BaseException:
                hooks.clear()
                faults.rollback(conn)
                raise
            finally:
                self._local.stack = None
                self._local.locks = None
        if run_hooks:
            for hook in hooks:
                hook()
            hooks.clear()

    @contextmanager
    def read(self) -> Iterator[Reader]:
        """A consistent snapshot on this thread's read connection."""
        conn = self._reader()
        conn.execute(self.dialect.begin_read)
        try:
            yield Reader(conn, self.dialect)
        finally:
            conn.execute("COMMIT")

    def _reader(self) -> Connection:
        """This thread's read connection (made on first use)."""
        conn: Connection | None = getattr(self._local, "conn", None)
        if conn is None:
            conn = self.dialect.connect()
            self._local.conn = conn
            with self._readers_lock:
                self._readers.append(conn)
        return conn

    def relay(self, kind: str, data: dict[str, Any]) -> None:
        """Send an event that nothing stores (a robot's live pose) to the other replicas at
        once: outside any transaction, on this thread's read connection. Best effort, as the
        relay itself is: a failure is logged, never raised."""
        if self._announcer is None:
            return
        try:
            self._announcer.send(self._reader(), [notify.Notice(kind, data, _unused)])
        except faults.DRIVER_ERRORS as e:
            log.warning("the %s event did not reach the other replicas: %s", kind, e)


def _unused(kind: str, data: dict[str, Any]) -> None:
    """A relayed event's local publication is the caller's; nothing to run at commit."""
