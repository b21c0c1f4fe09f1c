"""An iteration's update is computed off the writer thread, yet written with the result that
completes it in one transaction, and equal to the update computed inline."""

from __future__ import annotations

import os
import threading
from dataclasses import replace
from pathlib import Path
from typing import Any

import httpx
import pytest

from server import iteration
from server.iteration import UpdateNeeded
from server.learner import ExperimentSpec, Learner, ResultIn
from server.posting import UPDATE_NICENESS, UpdatePool
from server.store import Store
from server.strategies import get_strategy
from tests.servers import ThreadServer, experiment_body

BODY = experiment_body(method="cma-es", n_per_iteration=6, param_names=list("abcd"),
                       eta0=[0.0] * 4, sigma0=[1.0] * 4, seed=11)  # fmt: skip
#: the update aside holds on either store (tests/server/conftest.py); in-process, on SQLite
STORES = ("sqlite", "postgresql")


def returns_of(thetas: list[list[float]]) -> list[float]:
    return [-sum((t - 1.0) ** 2 for t in theta) for theta in thetas]


def test_over_http_the_update_runs_aside_and_equals_the_inline_one(
    live: ThreadServer, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    inline: list[str] = []
    real = iteration.prepare_update

    def on_the_writer(*args: Any) -> Any:
        inline.append(threading.current_thread().name)
        return real(*args)

    # in this process only the writer's fallback computes updates; the pool is another process
    monkeypatch.setattr(iteration, "prepare_update", on_the_writer)
    assert live.server.config.app.state.service.learner.updates.executor is not None
    with httpx.Client(base_url=live.url, timeout=10) as c:
        eid = c.post("/api/experiments", json=BODY).json()["id"]
        for _ in range(3):
            s = c.post(f"/api/experiments/{eid}/samples", json={"count": 6, "agent": "a"})
            samples = s.json()["samples"]
            rets = returns_of([x["theta"] for x in samples])
            *first, last = [
                {"sample_id": x["id"], "return": r} for x, r in zip(samples, rets, strict=True)
            ]
            assert c.post("/api/results", json={"results": first}).status_code == 200
            done = c.post(f"/api/samples/{last.pop('sample_id')}/result", json=last)
            assert done.json()["completed_iteration"] is True
        over_http = c.get(f"/api/experiments/{eid}/history").json()
    assert inline == []
    monkeypatch.undo()
    # the same experiment run in-process, every update computed inline on the writer's path
    store = Store.open(tmp_path / "inline.sqlite3")
    learner = Learner(store)
    spec = ExperimentSpec.from_fields({k: v for k, v in BODY.items()})
    iid = learner.create_experiment(spec).row.id
    for _ in range(3):
        samples_in = learner.lease(iid, 6, "a").samples
        for x, r in zip(samples_in, returns_of([list(t.theta) for t in samples_in]), strict=True):
            learner.post_result(x.id, ResultIn(r))
    inline_history = [
        {k: v for k, v in iteration.update_json(u).items() if k != "finished_at"}
        for u in learner.history(iid)
    ]
    store.close()
    assert [{k: v for k, v in h.items() if k != "finished_at"} for h in over_http] == (
        inline_history
    )


def test_an_update_prepared_from_other_returns_is_computed_again(tmp_path: Path) -> None:
    store = Store.open(tmp_path / "s.sqlite3")
    learner = Learner(store)
    spec = ExperimentSpec(
        name="e", task="t", method="ephe-ab-mean", param_names=["a"], eta0=[0.0], sigma0=[1.0],
        n_per_iteration=2,
    )  # fmt: skip
    eid = learner.create_experiment(spec).row.id
    a, b = learner.lease(eid, 2, "x").samples
    learner.post_result(a.id, ResultIn(1.0))
    with pytest.raises(UpdateNeeded) as needed:
        learner.post_result(b.id, ResultIn(5.0), defer=True)
    assert needed.value.inputs.returns == (1.0, 5.0)
    with store.read() as r:
        assert r.answered_count(eid, 0) == 1  # nothing written when deferred
    stale = iteration.prepare_update(get_strategy("ephe-ab-mean"), needed.value.inputs, 0.0)
    wrong = replace(stale, inputs=replace(stale.inputs, returns=(1.0, 9.0)))
    outcome = learner.post_result(b.id, ResultIn(5.0), prepared={b.id: wrong}, defer=True)
    assert outcome.completed_iteration
    (update,) = learner.history(eid)
    assert update.returns == (1.0, 5.0) and update.eta == stale.update.eta
    store.close()


def test_the_update_process_yields_the_cpu_to_the_server() -> None:
    pool = UpdatePool().start()
    try:
        assert pool.executor is not None
        niceness = pool.executor.submit(os.nice, 0).result(timeout=30)
    finally:
        pool.close()
    assert niceness == min(19, os.nice(0) + UPDATE_NICENESS)
