"""An experiment's start (its method's init and first ask) is drawn off the writer thread, so a
costly start (CMA-ES at a large dimension, or its library's first import: seconds) does not hold
up the other experiments' leases and results; the writer only inserts it."""

from __future__ import annotations

import threading
from typing import Any

import httpx
import pytest

import server.creation
from server.strategies import get_strategy
from tests.servers import experiment_body


class Recording:
    """A registered strategy whose ``init`` and ``ask`` note the thread they ran on."""

    def __init__(self, method: str, threads: list[str]) -> None:
        self.inner = get_strategy(method)
        self.threads = threads

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def init(self, *args: Any) -> Any:
        self.threads.append(threading.current_thread().name)
        return self.inner.init(*args)

    def ask(self, *args: Any) -> Any:
        self.threads.append(threading.current_thread().name)
        return self.inner.ask(*args)


@pytest.mark.parametrize("method", ["cma-es", "ephe-ab-mean"])
def test_the_start_is_drawn_off_the_writer_and_is_the_seeds_own(
    client: httpx.Client, monkeypatch: pytest.MonkeyPatch, method: str
) -> None:
    body = experiment_body(method=method, seed=11, n_per_iteration=6)
    reference = client.post("/api/experiments", json={**body, "name": "reference"})
    assert reference.status_code == 201
    threads: list[str] = []
    monkeypatch.setattr(server.creation, "get_strategy", lambda m: Recording(m, threads))
    created = client.post("/api/experiments", json=body)
    assert created.status_code == 201, created.text
    assert threads and "ephe-writer" not in threads, threads
    # the same seed draws the same first samples wherever the start is drawn
    thetas = [
        [
            s["theta"]
            for s in client.get(f"/api/experiments/{e.json()['id']}/samples").json()["samples"]
        ]
        for e in (reference, created)
    ]
    assert thetas[0] == thetas[1] and len(thetas[0]) == 6


def test_a_start_the_method_refuses_is_a_422_in_its_words(client: httpx.Client) -> None:
    body = experiment_body(method="cma-es", eta0=[1e32, 0.0])
    answer = client.post("/api/experiments", json=body)
    assert answer.status_code == 422, answer.text
    assert "cma-es: CMA-ES needs every |eta0|" in answer.json()["detail"]
    assert client.get("/api/experiments").json() == []
