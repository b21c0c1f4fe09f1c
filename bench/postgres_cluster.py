"""A real PostgreSQL server for the tests and benchmarks, on 127.0.0.1.

PostgreSQL refuses to run as root (CI runs as root), so when the tests run as root its
``initdb`` and ``pg_ctl`` run as the ``postgres`` user that Debian's package creates
(``runuser -u postgres --``). The cluster lives in a temporary directory, listens on a free
port of the loopback only (trust authentication is safe there and nowhere else), and is
stopped and removed at the end. Each test gets a database of its own (:meth:`new_database`).

The tests run it with ``fsync = off`` (fast; it is about power cuts of the test machine, which
no test makes); the benchmarks with ``fsync = on``, as a lab would, so that a commit costs its
disk sync as SQLite's ``synchronous = FULL`` does. What the tests check (a ``kill -9`` of a
*server replica* loses no acknowledged result) is about commits, which PostgreSQL still makes
at ``synchronous_commit = on``.
"""

from __future__ import annotations

import contextlib
import glob
import itertools
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from ephe.client.local_server import free_port

#: the user the cluster runs as when the tests run as root
SERVICE_USER = "postgres"
#: the URL of a running server that many test sessions share (:class:`SharedCluster`): a
#: mutation run starts one for all its mutants instead of one per mutant's test session
SHARED_ENV = "EPHE_TEST_POSTGRES"


def find_bindir() -> Path | None:
    """PostgreSQL's server programs: on PATH, or Debian's /usr/lib/postgresql/N/bin."""
    found = shutil.which("pg_ctl")
    if found:
        return Path(found).parent
    versions = sorted(glob.glob("/usr/lib/postgresql/*/bin/pg_ctl"), key=_version)
    return Path(versions[-1]).parent if versions else None


def _version(path: str) -> int:
    part = Path(path).parts[-3]
    return int(part) if part.isdigit() else 0


class PostgresCluster:
    def __init__(self, bindir: Path, *, fsync: bool = False) -> None:
        self.bindir = bindir
        self.fsync = fsync
        self.port = free_port()
        self.root = Path(tempfile.mkdtemp(prefix="ephe-pg-"))
        self.data = self.root / "data"
        self._names = itertools.count(1)
        self._as_root = os.geteuid() == 0

    def _run(self, *args: str) -> None:
        command = [str(self.bindir / args[0]), *args[1:]]
        if self._as_root:
            command = ["runuser", "-u", SERVICE_USER, "--", *command]
        subprocess.run(command, check=True, capture_output=True, timeout=120)

    def start(self) -> PostgresCluster:
        if self._as_root:
            shutil.chown(self.root, SERVICE_USER)
        self._run("initdb", "-D", str(self.data), "-A", "trust", "-U", "ephe", "-E", "UTF8",
                  "--no-sync")  # fmt: skip
        options = (
            f"-c listen_addresses=127.0.0.1 -c port={self.port} "
            f"-c unix_socket_directories={self.root} -c max_connections=300 "
            + ("" if self.fsync else "-c fsync=off -c full_page_writes=off ")
            + "-c synchronous_commit=on"
        )
        self._run("pg_ctl", "-D", str(self.data), "-l", str(self.root / "log"), "-o", options,
                  "-w", "-t", "60", "start")  # fmt: skip
        return self

    def url(self, database: str = "postgres") -> str:
        return f"postgresql://ephe@127.0.0.1:{self.port}/{database}"

    def new_database(self) -> str:
        """A fresh, empty database; its URL."""
        import psycopg

        name = self._new_name()
        with psycopg.connect(self.url(), autocommit=True) as conn:
            conn.execute(f"CREATE DATABASE {name}")
        return self.url(name)

    def _new_name(self) -> str:
        return f"test_{next(self._names)}"

    def stop(self) -> None:
        try:
            self._run("pg_ctl", "-D", str(self.data), "-m", "immediate", "-w", "stop")
        finally:
            shutil.rmtree(self.root, ignore_errors=True)


class SharedCluster(PostgresCluster):
    """A server this process did not start (its URL in :data:`SHARED_ENV`): the databases made
    here are named after this process and dropped by :meth:`stop`, which leaves the server up."""

    def __init__(self, url: str) -> None:  # nothing of the base's: no directory, no server
        self._base = url.rpartition("/")[0]
        self._names = itertools.count(1)
        self._made: list[str] = []

    def start(self) -> SharedCluster:
        return self

    def url(self, database: str = "postgres") -> str:
        return f"{self._base}/{database}"

    def _new_name(self) -> str:
        name = f"test_{os.getpid()}_{next(self._names)}"
        self._made.append(name)
        return name

    def stop(self) -> None:
        import psycopg

        # best effort: a session that ends with connections left open still drops its databases
        with contextlib.suppress(psycopg.Error), psycopg.connect(self.url(), autocommit=True) as c:
            for name in self._made:
                c.execute(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)")
