"""The server's tests run on SQLite; a module that declares ``STORES`` runs on each store."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from server.store import Store


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    stores = getattr(metafunc.module, "STORES", None)
    if stores and "store_kind" in metafunc.fixturenames:
        metafunc.parametrize("store_kind", stores)


@pytest.fixture
def store(store_location: str) -> Iterator[Store]:
    """An open store at ``store_location`` (either kind, as the module's ``STORES`` say)."""
    s = Store.open(store_location)
    try:
        yield s
    finally:
        s.close()
