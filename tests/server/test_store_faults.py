"""A COMMIT that fails, in the store's words: a full disk is StoreFull, anything else
CommitFailed naming SQLite's reason; either way the transaction is rolled back first."""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Any

import pytest

from server.store import Store, faults


class FailingCommit:
    """A connection whose COMMIT fails with ``error``; it records what it was asked."""

    def __init__(self, error: sqlite3.Error) -> None:
        self.error = error
        self.statements: list[str] = []
        self.in_transaction = True

    def execute(self, sql: str, parameters: Any = (), /) -> Any:
        self.statements.append(sql)
        if sql == "COMMIT":
            raise self.error
        if sql == "ROLLBACK":
            self.in_transaction = False


def error(message: str, code: int) -> sqlite3.OperationalError:
    e = sqlite3.OperationalError(message)
    e.sqlite_errorcode = code  # type: ignore[attr-defined]
    return e


def test_a_full_disk_at_commit_is_store_full_after_a_rollback() -> None:
    conn = FailingCommit(error("database or disk is full", sqlite3.SQLITE_FULL))
    with pytest.raises(faults.StoreFull, match="the disk that holds the store is full"):
        faults.commit(conn)  # type: ignore[arg-type]
    assert conn.statements == ["COMMIT", "ROLLBACK"]


def test_another_failed_commit_names_its_reason_after_a_rollback() -> None:
    conn = FailingCommit(error("disk I/O error", sqlite3.SQLITE_IOERR))
    with pytest.raises(faults.CommitFailed) as e:
        faults.commit(conn)  # type: ignore[arg-type]
    assert not isinstance(e.value, faults.StoreFull)
    assert str(e.value) == (
        "the store could not commit (disk I/O error): nothing of this request was recorded; retry"
    )
    assert conn.statements == ["COMMIT", "ROLLBACK"]


def test_a_closed_store_says_so(tmp_path: Path) -> None:
    store = Store.open(tmp_path / "s.sqlite3")
    store.close()
    with pytest.raises(RuntimeError, match=r"^the store is closed$"), store.write():
        pass
    store.close()  # twice is harmless


def test_which_errors_are_store_faults() -> None:
    full = error("database or disk is full", sqlite3.SQLITE_FULL)
    assert isinstance(faults.as_fault(full), faults.StoreFull)
    assert faults.as_fault(error("database is locked", sqlite3.SQLITE_BUSY)) is None
    assert faults.as_fault(ValueError("a bug")) is None
    own = faults.CommitFailed("x")
    assert faults.as_fault(own) is own
    assert str(faults.StoreFull()) == (
        "the disk that holds the store is full: nothing of this request was recorded. Free "
        "space on it; the server goes on by itself once there is room, so retry later"
    )


def test_a_group_rolled_back_by_sqlite_for_no_known_reason_says_so(tmp_path: Path) -> None:
    store = Store.open(tmp_path / "s.sqlite3")
    store._local.abort = None  # what a group starts with: no cause recorded yet
    aborted = store._aborted()
    assert isinstance(aborted, faults.GroupAborted)
    assert str(aborted) == (
        "the store could not commit (the group's transaction was rolled back by SQLite): "
        "nothing of this request was recorded; retry"
    )
    store.close()
