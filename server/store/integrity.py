"""The store's integrity: a damaged file is refused at start (and on demand), never served.

A truncated or overwritten database otherwise starts silently and answers 500 "database disk
image is malformed" later; a 0-byte file (an emptied or half-copied database) would start as a
new lab and hand out ids that old journals already hold. Both are refused with a message that
says what to do. SQLite's ``quick_check`` (page structure, O(file)) runs at every start;
``integrity_check`` (also index contents) on demand, with ``ephe-server check``.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Literal

SQLITE_MAGIC = b"SQLite format 3\x00"

#: what to do about a damaged store, said with every refusal
ADVICE = (
    "The server does not start on it, so nothing more is lost. Copy the file aside together "
    "with its -wal and -shm files (never delete those: they hold committed results). Then "
    "restore the latest backup (made with 'ephe-server backup --db FILE --out BACKUP'; see "
    "docs/operations.md), or start a new lab with another --db. 'sqlite3 FILE .recover' may "
    "salvage what is still readable."
)


class StoreDamaged(Exception):
    """The file is not a sound ephe-lab store; ``str(error)`` says why and what to do."""

    def __init__(self, path: Path | str, problem: str) -> None:
        super().__init__(f"{path}: {problem}. {ADVICE}")
        self.path = path
        self.problem = problem


def check(path: Path, level: Literal["quick", "full"] = "quick") -> None:
    """Raise :class:`StoreDamaged` unless ``path`` is a sound store or does not exist yet."""
    if not path.exists():
        return
    if path.stat().st_size == 0:
        problem = (
            "the file is empty (0 bytes), so it is no store; a new lab is only made where no "
            "file exists, since an emptied database would hand out ids its agents already hold"
        )
        # SQLite deletes the -wal of a 0-byte database when it opens it, committed results
        # and all: never open it, not even to check it.
        wal = Path(f"{path}-wal")
        if wal.exists() and wal.stat().st_size > 0:
            problem += f" (its -wal file, {wal.stat().st_size} bytes, is left as it is)"
        raise StoreDamaged(path, problem)
    with path.open("rb") as f:
        head = f.read(len(SQLITE_MAGIC))
    if head != SQLITE_MAGIC:
        raise StoreDamaged(path, "the file is not an SQLite database (its header is wrong)")
    try:
        problems = _sqlite_check(path, level)
    except sqlite3.DatabaseError as e:
        raise StoreDamaged(path, f"SQLite cannot read it ({e})") from None
    if problems:
        raise StoreDamaged(path, "SQLite finds it damaged: " + "; ".join(problems[:5]))


def _sqlite_check(path: Path, level: Literal["quick", "full"]) -> list[str]:
    conn = sqlite3.connect(path, isolation_level=None, timeout=30.0)
    try:
        pragma = "quick_check" if level == "quick" else "integrity_check"
        found = [str(r[0]) for r in conn.execute(f"PRAGMA {pragma}")]
        problems = [] if found == ["ok"] else found
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if tables and "schema_migrations" not in tables:
            problems.append(
                f"it is an SQLite database of something else (tables {sorted(tables)[:5]}), "
                "not an ephe-lab store"
            )
        if level == "full":
            problems += [f"foreign key {r}" for r in conn.execute("PRAGMA foreign_key_check")]
        return problems
    finally:
        conn.close()
