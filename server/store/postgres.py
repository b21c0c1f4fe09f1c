"""The store on PostgreSQL: several server replicas on one database (``--db postgresql://…``).

What differs from SQLite is in :class:`Postgres` (see :mod:`server.store.dialect`): a write
is ``BEGIN`` at read committed and locks the rows it decides on, so two replicas serialise on
an experiment's row where one SQLite writer serialised everything; a commit is durable with
``synchronous_commit = on`` (the server's default and ``--synchronous FULL``); the file checks
and the online backup are PostgreSQL's own tools (``pg_dump``, ``pg_amcheck``).
"""

from __future__ import annotations

from collections.abc import Iterable
from functools import lru_cache
from typing import Any, ClassVar

from server.store.dialect import Dialect, Durability, pg_ddl
from server.store.faults import Connection, Cursor
from server.store.integrity import StoreDamaged

#: the URL schemes that name a PostgreSQL database
SCHEMES = ("postgresql://", "postgres://")
#: the advisory lock that keeps two starting replicas from migrating at once
SCHEMA_LOCK = 0x45504845  # "EPHE"
BACKUP_ADVICE = (
    "on PostgreSQL, back up with its own tools (pg_dump, or a base backup with WAL archiving) "
    "and check with pg_amcheck; 'ephe-server check' and 'backup' work on an SQLite file"
)


def is_url(location: object) -> bool:
    return isinstance(location, str) and location.startswith(SCHEMES)


@lru_cache(maxsize=512)
def placeholders(sql: str) -> str:
    """``?`` placeholders as psycopg's ``%s`` (the store's SQL has no ``?`` or ``%`` in text)."""
    return sql.replace("%", "%%").replace("?", "%s")


class PgConnection:
    """A psycopg connection in autocommit mode (the store issues ``BEGIN``/``COMMIT``) that
    speaks the store's ``?`` SQL, and reconnects by itself between transactions after the
    database went away (a restart or a failover), so the service recovers without a restart."""

    def __init__(self, url: str, session: tuple[str, ...] = ()) -> None:
        import psycopg

        self._psycopg = psycopg
        self.url = url
        #: statements that set up each (re)opened session
        self.session = session
        self._conn = self._open()

    def _open(self) -> Any:
        conn = self._psycopg.connect(self.url, autocommit=True, connect_timeout=10)
        for statement in self.session:
            conn.execute(statement)
        return conn

    @property
    def in_transaction(self) -> bool:
        status = self._conn.info.transaction_status
        return bool(status != self._psycopg.pq.TransactionStatus.IDLE) and not self._conn.broken

    @property
    def backend_pid(self) -> int:
        return int(self._conn.info.backend_pid)

    def execute(self, sql: str, parameters: Any = (), /) -> Cursor:
        if (self._conn.broken or self._conn.closed) and sql.startswith("BEGIN"):
            self._conn = self._open()
        cursor: Cursor = self._conn.execute(placeholders(sql), parameters or None)
        return cursor

    def executemany(self, sql: str, parameters: Iterable[Any], /) -> Any:
        with self._conn.cursor() as cur:
            cur.executemany(placeholders(sql), list(parameters))

    def close(self) -> None:
        self._conn.close()


class Postgres(Dialect):
    name: ClassVar[str] = "postgresql"
    row_locks: ClassVar[bool] = True
    begin_write: ClassVar[str] = "BEGIN"
    # one snapshot for the whole read, as SQLite's read transaction is
    begin_read: ClassVar[str] = "BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY"
    # SQLite's instr(), which the list's filters use (server/store/listing.py)
    setup: ClassVar[tuple[str, ...]] = (
        "CREATE OR REPLACE FUNCTION instr(haystack text, needle text) RETURNS integer "
        "LANGUAGE sql IMMUTABLE AS 'SELECT strpos(haystack, needle)'",
    )

    def __init__(self, url: str, synchronous: Durability = "FULL") -> None:
        self.url = url
        self.synchronous = synchronous

    def __str__(self) -> str:
        # never the password
        head, _, tail = self.url.rpartition("@")
        return self.url if not head else f"{self.url.split('://')[0]}://…@{tail}"

    def check(self) -> None:
        """Refuse a database that holds tables but no ephe-lab store."""
        conn = PgConnection(self.url)
        try:
            rows = conn.execute(
                "SELECT table_name FROM information_schema.tables WHERE table_schema = "
                "current_schema()"
            ).fetchall()
        finally:
            conn.close()
        tables = sorted(str(r[0]) for r in rows)
        if tables and "schema_migrations" not in tables:
            raise StoreDamaged(
                str(self),
                f"it is a database of something else (tables {tables[:5]}), not an ephe-lab store",
            )

    def connect(self) -> Connection:
        level = "on" if self.synchronous == "FULL" else "off"
        return PgConnection(self.url, (f"SET synchronous_commit = {level}",))

    def set_durability(self, conn: Connection, level: Durability, current: str) -> str:
        return current  # the session's level stays; a transaction that differs says so below

    def in_transaction_durability(self, conn: Connection, level: Durability) -> None:
        if level != self.synchronous:
            conn.execute(f"SET LOCAL synchronous_commit = {'on' if level == 'FULL' else 'off'}")

    def ddl(self, statement: str) -> str:
        return pg_ddl(statement)

    def lock_schema(self, conn: Connection) -> None:
        conn.execute("SELECT pg_advisory_xact_lock(?)", (SCHEMA_LOCK,))

    def skip_locked(self) -> str:
        return " FOR UPDATE SKIP LOCKED"

    def for_update(self) -> str:
        return " FOR UPDATE"

    def for_sample(self) -> str:
        # not FOR UPDATE: the foreign keys' checks (FOR KEY SHARE) of rows that name the
        # sample need not wait for it
        return " FOR NO KEY UPDATE"

    def nowait(self) -> str:
        return " NOWAIT"
