"""Which of PostgreSQL's errors are which store faults, word for word: a full disk (507), another
replica's hold (the writer runs the request again), a failure a retry may not meet (503), and
anything else (no fault: a bug is not the disk's)."""

from __future__ import annotations

import sqlite3

import psycopg
from psycopg import errors

from server.store import faults


class _Rolled(psycopg.DatabaseError):
    """An error of SQLSTATE class 40 whatever class the driver gives it."""

    sqlstate = "40003"


class _Cut(psycopg.DatabaseError):
    sqlstate = "08006"


def test_a_full_disk_on_postgresql_is_store_full_and_other_resources_are_not() -> None:
    assert isinstance(faults.as_fault(errors.DiskFull("could not extend file")), faults.StoreFull)
    assert faults.is_full(errors.DiskFull("x")) and not faults.is_full(errors.OutOfMemory("x"))


def test_contention_is_named_by_the_errors_first_line_or_else_its_state() -> None:
    held = faults.as_fault(errors.LockNotAvailable(" could not obtain lock on row\nDETAIL: 7 "))
    assert str(held) == (
        "another server replica held what this request needed (could not obtain lock on row): "
        "nothing of it was recorded; retry"
    )
    bare = faults.as_fault(errors.DeadlockDetected(""))
    assert isinstance(bare, faults.Contended)
    assert str(bare).startswith(
        "another server replica held what this request needed (SQLSTATE 40P01)"
    )


def test_a_rolled_back_transaction_or_a_lost_connection_is_a_failed_commit_by_its_state() -> None:
    for error in (_Rolled("  rolled back by the server\n"), _Cut("  the link is gone\n")):
        assert faults.is_transient(error)
        fault = faults.as_fault(error)
        assert type(fault) is faults.CommitFailed
        assert str(fault).startswith(f"the store could not commit ({str(error).strip()}): ")


def test_a_connection_that_failed_without_a_state_or_was_shut_down_is_a_failed_commit() -> None:
    for error in (
        psycopg.OperationalError("server closed the connection unexpectedly"),
        errors.AdminShutdown("terminating connection due to administrator command"),
    ):
        assert faults.is_transient(error)
        assert type(faults.as_fault(error)) is faults.CommitFailed


def test_other_errors_are_no_fault_of_the_store() -> None:
    bug = errors.UndefinedTable("relation samples does not exist")
    assert not faults.is_transient(bug) and faults.as_fault(bug) is None
    assert not faults.is_transient(sqlite3.OperationalError("database is locked"))
    # not a driver's error, whatever it carries
    for state in ("53100", "40001", "40003"):
        odd = ValueError("not the database's")
        odd.sqlstate = state  # type: ignore[attr-defined]
        assert faults.as_fault(odd) is None
