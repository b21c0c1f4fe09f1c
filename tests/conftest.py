"""Fixtures shared by every test package: a fresh learner server on loopback per test."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from bench.postgres_cluster import SHARED_ENV, PostgresCluster, SharedCluster, find_bindir
from server.settings import Settings, db_location
from tests.servers import ThreadServer


@pytest.fixture(scope="session")
def postgres_cluster() -> Iterator[PostgresCluster]:
    """One PostgreSQL server for the whole session, started by the first test that needs it
    (or one already running that many sessions share: :data:`SHARED_ENV`)."""
    shared = os.environ.get(SHARED_ENV)
    cluster = SharedCluster(shared) if shared else _start_cluster()
    try:
        yield cluster
    finally:
        cluster.stop()


def _start_cluster() -> PostgresCluster:
    bindir = find_bindir()
    if bindir is None:
        # scripts/test installs PostgreSQL and sets EPHE_REQUIRE_POSTGRES: there it cannot skip
        if os.environ.get("EPHE_REQUIRE_POSTGRES"):
            pytest.fail("PostgreSQL's server programs (pg_ctl) are not installed")
        pytest.skip("PostgreSQL is not installed (apt-get install postgresql)")
    return PostgresCluster(bindir).start()


@pytest.fixture
def store_kind() -> str:
    """Which store a test's server uses; a module with ``STORES = ("sqlite", "postgresql")``
    runs its tests on both (tests/server/conftest.py)."""
    return "sqlite"


@pytest.fixture
def store_location(store_kind: str, tmp_path: Path, request: pytest.FixtureRequest) -> str:
    """A fresh store: an SQLite file's path, or the URL of a new PostgreSQL database."""
    if store_kind == "postgresql":
        cluster: PostgresCluster = request.getfixturevalue("postgres_cluster")
        return cluster.new_database()
    return str(tmp_path / "ephe.sqlite3")


@pytest.fixture
def settings(store_location: str) -> Settings:
    return Settings(**db_location(store_location))  # type: ignore[arg-type]


@pytest.fixture
def live(settings: Settings) -> Iterator[ThreadServer]:
    server = ThreadServer(settings).start()
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture
def client(live: ThreadServer) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=live.url, timeout=10) as c:
        yield c
