"""When the disk says no: a full disk or a failed commit, in the store's own words.

A commit that fails leaves nothing behind: the transaction is rolled back, every request of
its group is answered with the error, and none of its events is published (their hooks are
dropped). The connection stays usable, so the service recovers by itself once the disk has
room again. The HTTP layer answers :class:`StoreFull` with 507 and any other
:class:`StoreFault` with 503.
"""

from __future__ import annotations

import contextlib
import sqlite3
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import Any, Protocol

try:  # the PostgreSQL driver is the optional extra ``postgres``
    import psycopg

    #: the errors a database driver raises for a statement or a commit that failed
    DRIVER_ERRORS: tuple[type[Exception], ...] = (sqlite3.Error, psycopg.Error)
    _PG_OPERATIONAL: type[Exception] | None = psycopg.OperationalError
except ImportError:  # pragma: no cover - without the extra only SQLite is served
    DRIVER_ERRORS = (sqlite3.Error,)
    _PG_OPERATIONAL = None

#: PostgreSQL's SQLSTATE for a full disk (class 53, insufficient resources)
PG_DISK_FULL = "53100"


class Cursor(Protocol):
    """What the store reads of a statement's result (SQLite's and psycopg's cursors)."""

    @property
    def rowcount(self) -> int: ...

    def fetchone(self) -> Any: ...

    def fetchall(self) -> list[Any]: ...

    def __iter__(self) -> Iterator[Any]: ...


class Connection(Protocol):
    """What the store needs of its connections (a test double records and fails it)."""

    @property
    def in_transaction(self) -> bool: ...

    def execute(self, sql: str, parameters: Any = (), /) -> Cursor: ...

    def executemany(self, sql: str, parameters: Iterable[Any], /) -> Any: ...

    def close(self) -> None: ...


class StoreFault(Exception):
    """The store could not record a write; nothing of it was recorded."""


class StoreFull(StoreFault):
    def __init__(self) -> None:
        super().__init__(
            "the disk that holds the store is full: nothing of this request was recorded. "
            "Free space on it; the server goes on by itself once there is room, so retry later"
        )


class CommitFailed(StoreFault):
    def __init__(self, reason: str) -> None:
        super().__init__(
            f"the store could not commit ({reason}): nothing of this request was recorded; retry"
        )


class Contended(StoreFault):
    """Another server replica held a row this write needed at that moment (a lock taken out
    of order, :mod:`server.store.lock_order`; a deadlock; a key it inserted at once). The
    group writer runs such a request again after its group committed."""

    def __init__(self, reason: str) -> None:
        super().__init__(
            f"another server replica held what this request needed ({reason}): nothing of it "
            "was recorded; retry"
        )


class GroupAborted(CommitFailed):
    """SQLite rolled a group's transaction back on its own (a full disk, an I/O error)."""


def is_full(error: BaseException) -> bool:
    if getattr(error, "sqlstate", None) == PG_DISK_FULL:
        return True
    return getattr(error, "sqlite_errorcode", None) == sqlite3.SQLITE_FULL


#: PostgreSQL's SQLSTATEs of a write that met another replica's: a lock not available at once
#: (55P03, a NOWAIT out of the lock order), a deadlock (40P01), a serialization failure
#: (40001), and a unique key that another replica's transaction took at the same moment
#: (23505: the retry then finds that replica's row, e.g. the first answer of an
#: Idempotency-Key)
PG_CONTENDED = ("55P03", "40P01", "40001", "23505")

#: PostgreSQL's other SQLSTATEs of a write that a retry may not meet: the rest of class 40
#: (transaction rollback) and a lost connection (class 08, the store reconnects)
PG_TRANSIENT = ("40", "08")


def is_transient(error: BaseException) -> bool:
    """True for PostgreSQL's errors that a retry may not meet (:data:`PG_TRANSIENT`) and for a
    connection that failed without a state (the server went away)."""
    if _PG_OPERATIONAL is not None and isinstance(error, _PG_OPERATIONAL):
        return True
    state = getattr(error, "sqlstate", None) or ""
    return state.startswith(PG_TRANSIENT)


def as_fault(error: BaseException) -> StoreFault | None:
    """The store fault ``error`` is or stands for (a full disk), if any."""
    if isinstance(error, StoreFault):
        return error
    if isinstance(error, DRIVER_ERRORS) and is_full(error):
        return StoreFull()
    state = getattr(error, "sqlstate", None)
    if isinstance(error, DRIVER_ERRORS) and state in PG_CONTENDED:
        return Contended((str(error).strip().splitlines() or [f"SQLSTATE {state}"])[0])
    if isinstance(error, DRIVER_ERRORS) and is_transient(error):
        return CommitFailed(str(error).strip())
    return None


@contextmanager
def translated() -> Iterator[None]:
    """A full disk met by any statement inside becomes :class:`StoreFull`."""
    try:
        yield
    except DRIVER_ERRORS as e:
        fault = as_fault(e)
        if fault is not None:
            raise fault from e
        raise


def commit(conn: Connection) -> None:
    """COMMIT, or raise :class:`StoreFull` / :class:`CommitFailed` (then roll back)."""
    try:
        conn.execute("COMMIT")
    except DRIVER_ERRORS as e:
        rollback(conn)
        raise (StoreFull() if is_full(e) else CommitFailed(str(e))) from e


def rollback(conn: Connection) -> None:
    """Roll back what is still open; SQLite may have done so itself already."""
    if conn.in_transaction:
        # an error here means nothing is left to undo: the next BEGIN starts clean
        with contextlib.suppress(*DRIVER_ERRORS):
            conn.execute("ROLLBACK")
