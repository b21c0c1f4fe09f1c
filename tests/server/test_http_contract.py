"""The learner's HTTP contract, over real HTTP on loopback."""

from __future__ import annotations

import json
import math
import time
from typing import Any

import httpx
import numpy as np
import pytest

from tests.servers import ThreadServer, experiment_body

#: the contract holds on either store (tests/server/conftest.py)
STORES = ("sqlite", "postgresql")


def create(client: httpx.Client, **overrides: Any) -> dict[str, Any]:
    r = client.post("/api/experiments", json=experiment_body(**overrides))
    assert r.status_code == 201, r.text
    return r.json()  # type: ignore[no-any-return]


def lease(client: httpx.Client, eid: int, count: int, agent: str = "a1") -> dict[str, Any]:
    r = client.post(f"/api/experiments/{eid}/samples", json={"count": count, "agent": agent})
    assert r.status_code == 200, r.text
    return r.json()  # type: ignore[no-any-return]


def post(client: httpx.Client, sid: int, ret: float, **extra: Any) -> httpx.Response:
    return client.post(f"/api/samples/{sid}/result", json={"return": ret, **extra})


def test_healthz(client: httpx.Client) -> None:
    r = client.get("/healthz")
    assert r.status_code == 200
    assert r.json()["status"] == "ok"
    assert r.json()["schema_version"] >= 1


def test_create_and_read_experiment(client: httpx.Client) -> None:
    exp = create(client, name="cart", task="cartpole", options={})
    assert exp["id"] >= 1
    assert exp["iteration"] == 0
    assert exp["status"] == "running"
    assert exp["eta"] == [0.0, 0.0] and exp["sigma"] == [1.0, 1.0]
    assert exp["progress"] == {"answered": 0, "leased": 0, "free": 4}
    assert client.get(f"/api/experiments/{exp['id']}").json()["name"] == "cart"
    listed = client.get("/api/experiments").json()
    assert [e["id"] for e in listed] == [exp["id"]]
    assert client.get("/api/experiments", params={"status": "finished"}).json() == []


def test_lease_never_more_than_the_iteration_needs(client: httpx.Client) -> None:
    exp = create(client)
    first = lease(client, exp["id"], 3)
    assert first["next"] == "work"
    assert [s["index"] for s in first["samples"]] == [0, 1, 2]
    second = lease(client, exp["id"], 10, agent="a2")
    assert len(second["samples"]) == 1
    third = lease(client, exp["id"], 5, agent="a3")
    assert third["samples"] == []
    assert third["next"] == "wait"
    assert 0 < third["retry_after"] <= 5
    ids = {s["id"] for s in first["samples"] + second["samples"]}
    assert len(ids) == 4
    for s in first["samples"]:
        assert len(s["theta"]) == 2
        assert s["lease_expires_at"] > time.time()


def test_iteration_update_matches_the_closed_form(client: httpx.Client) -> None:
    """EPHE-AB-mean (Eq. 6): weights max(0, R − mean R), η and σ their weighted moments."""
    exp = create(client, n_per_iteration=4)
    samples = lease(client, exp["id"], 4)["samples"]
    thetas = np.array([s["theta"] for s in samples])
    returns = np.array([1.0, 2.0, 4.0, 9.0])
    answers = [post(client, s["id"], float(r)) for s, r in zip(samples, returns, strict=True)]
    assert all(a.status_code == 200 for a in answers)
    assert [a.json()["completed_iteration"] for a in answers] == [False, False, False, True]
    history = client.get(f"/api/experiments/{exp['id']}/history").json()
    assert len(history) == 1
    h = history[0]
    w = np.maximum(0.0, returns - returns.mean())  # mean 4 → weights [0, 0, 0, 5]
    eta = (w[:, None] * thetas).sum(0) / w.sum()
    sigma = np.sqrt((w[:, None] * (thetas - eta) ** 2).sum(0) / w.sum())
    assert h["iteration"] == 0
    assert h["returns"] == returns.tolist()
    assert h["mean"] == pytest.approx(4.0)
    assert h["sd"] == pytest.approx(np.std(returns, ddof=1))
    assert h["se"] == pytest.approx(np.std(returns, ddof=1) / 2)
    assert h["baseline"] == pytest.approx(4.0)
    assert h["discarded"] == 3
    assert h["eta"] == pytest.approx(eta.tolist())
    assert h["sigma"] == pytest.approx(sigma.tolist())
    now = client.get(f"/api/experiments/{exp['id']}").json()
    assert now["iteration"] == 1
    assert now["eta"] == pytest.approx(eta.tolist())
    assert now["progress"]["free"] == 4


def test_same_post_twice_counts_once(client: httpx.Client) -> None:
    exp = create(client)
    s = lease(client, exp["id"], 1)["samples"][0]
    first = post(client, s["id"], 3.5)
    again = post(client, s["id"], 3.5)
    assert first.status_code == again.status_code == 200
    assert first.json() == again.json()
    assert client.get(f"/api/experiments/{exp['id']}").json()["progress"]["answered"] == 1


def test_different_return_for_an_answered_sample_is_409_and_on_record(
    client: httpx.Client,
) -> None:
    exp = create(client)
    s = lease(client, exp["id"], 1)["samples"][0]
    assert post(client, s["id"], 3.5).status_code == 200
    r = post(client, s["id"], 4.5, agent="late")
    assert r.status_code == 409
    assert "already has the return 3.5" in r.json()["detail"]
    rejected = client.get(f"/api/experiments/{exp['id']}/rejected").json()
    assert [(x["sample_id"], x["return"], x["agent"]) for x in rejected] == [(s["id"], 4.5, "late")]


def test_result_for_an_older_iteration_is_409_kept_not_used(client: httpx.Client) -> None:
    exp = create(client, n_per_iteration=2)
    samples = lease(client, exp["id"], 2)["samples"]
    for s, r in zip(samples, [1.0, 2.0], strict=True):
        assert post(client, s["id"], r).status_code == 200
    r = post(client, samples[0]["id"], 7.0)
    assert r.status_code == 409
    assert "iteration 0, which is over" in r.json()["detail"]
    history = client.get(f"/api/experiments/{exp['id']}/history").json()
    assert history[0]["returns"] == [1.0, 2.0]
    assert client.get(f"/api/experiments/{exp['id']}/rejected").json()[0]["return"] == 7.0


class Clock:
    """The learner's injected clock: tests move it instead of waiting for it."""

    def __init__(self) -> None:
        self.now = time.time()

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock(live: ThreadServer) -> Clock:
    clock = Clock()
    live.server.config.app.state.service.learner.clock = clock
    return clock


def test_an_expired_lease_goes_to_the_next_agent(client: httpx.Client, clock: Clock) -> None:
    exp = create(client, n_per_iteration=2, lease_seconds=30)
    taken = lease(client, exp["id"], 2, agent="dead")["samples"]
    assert lease(client, exp["id"], 2, agent="alive")["samples"] == []
    clock.now += 30
    again = lease(client, exp["id"], 2, agent="alive")["samples"]
    assert [s["id"] for s in again] == [s["id"] for s in taken]
    assert [s["theta"] for s in again] == [s["theta"] for s in taken]
    for s in again:
        assert post(client, s["id"], 1.0 + s["index"]).status_code == 200
    listed = client.get(f"/api/experiments/{exp['id']}/samples", params={"iteration": 0}).json()
    assert {s["agent"] for s in listed["samples"]} == {"alive"}
    assert all(s["lease_count"] == 2 for s in listed["samples"])


def test_lease_renewal_keeps_a_long_episode(client: httpx.Client, clock: Clock) -> None:
    exp = create(client, n_per_iteration=2, lease_seconds=30)
    s = lease(client, exp["id"], 1, agent="robot")["samples"][0]
    assert s["lease_expires_at"] == clock.now + 30
    clock.now += 20
    r = client.post(f"/api/samples/{s['id']}/lease", json={"agent": "robot"})
    assert r.status_code == 200
    assert r.json()["lease_expires_at"] == clock.now + 30 > s["lease_expires_at"]
    clock.now += 20  # past the first expiry: the renewed lease still holds the sample
    assert lease(client, exp["id"], 2, agent="thief")["samples"][0]["id"] != s["id"]
    other = client.post(f"/api/samples/{s['id']}/lease", json={"agent": "someone"})
    assert other.status_code == 409


def test_every_sample_records_its_agent(client: httpx.Client) -> None:
    exp = create(client, n_per_iteration=3)
    a = lease(client, exp["id"], 1, agent="robot-1")["samples"]
    b = lease(client, exp["id"], 2, agent="sim-7")["samples"]
    for s in a + b:
        post(client, s["id"], 1.0)
    hist = client.get(f"/api/experiments/{exp['id']}/samples", params={"iteration": 0}).json()
    assert [s["agent"] for s in hist["samples"]] == ["robot-1", "sim-7", "sim-7"]
    agents = client.get(f"/api/experiments/{exp['id']}").json()["agents"]
    assert {a["name"]: a["answered"] for a in agents} == {"robot-1": 1, "sim-7": 2}


@pytest.mark.parametrize("mode", ["resample", "clip"])
def test_bounds_are_never_exceeded(client: httpx.Client, mode: str) -> None:
    lower, upper = [-0.5, None], [0.5, 0.1]
    exp = create(
        client,
        n_per_iteration=50,
        sigma0=[2.0, 2.0],
        bounds={"lower": lower, "upper": upper, "mode": mode},
    )
    samples = lease(client, exp["id"], 50)["samples"]
    thetas = np.array([s["theta"] for s in samples])
    assert (thetas[:, 0] >= -0.5).all() and (thetas[:, 0] <= 0.5).all()
    assert (thetas[:, 1] <= 0.1).all()
    if mode == "resample":
        # resampled rows follow the truncated Gaussian: values pile up on the box only by clipping
        assert np.mean(np.isclose(np.abs(thetas[:, 0]), 0.5)) < 0.2
    else:
        assert np.mean(np.isclose(np.abs(thetas[:, 0]), 0.5)) > 0.5


def test_finished_experiment_tells_agents_to_stop(client: httpx.Client) -> None:
    exp = create(client, n_per_iteration=2, max_iterations=1)
    for s in lease(client, exp["id"], 2)["samples"]:
        post(client, s["id"], 1.0 + s["index"])
    now = client.get(f"/api/experiments/{exp['id']}").json()
    assert now["status"] == "finished"
    answer = lease(client, exp["id"], 1)
    assert answer["samples"] == [] and answer["next"] == "stop"


def test_pause_resume_stop(client: httpx.Client) -> None:
    exp = create(client, n_per_iteration=2)
    held = lease(client, exp["id"], 1)["samples"][0]
    assert client.post(f"/api/experiments/{exp['id']}/pause").json()["status"] == "paused"
    paused = lease(client, exp["id"], 1)
    assert paused["samples"] == [] and paused["next"] == "wait"
    assert post(client, held["id"], 2.0).status_code == 200  # work already done is taken
    assert client.post(f"/api/experiments/{exp['id']}/resume").json()["status"] == "running"
    s = lease(client, exp["id"], 1)["samples"][0]
    assert client.post(f"/api/experiments/{exp['id']}/stop").json()["status"] == "finished"
    late = post(client, s["id"], 1.0)
    assert late.status_code == 409 and "stopped" in late.json()["detail"]
    assert client.post(f"/api/experiments/{exp['id']}/resume").status_code == 409


def test_long_poll_returns_when_the_next_iteration_starts(live: ThreadServer) -> None:
    with httpx.Client(base_url=live.url, timeout=10) as c:
        exp = create(c, n_per_iteration=2)
        samples = lease(c, exp["id"], 2)["samples"]
        post(c, samples[0]["id"], 1.0)

        import threading

        got: dict[str, Any] = {}

        def waiter() -> None:
            with httpx.Client(base_url=live.url, timeout=10) as c2:
                t0 = time.monotonic()
                r = c2.post(
                    f"/api/experiments/{exp['id']}/samples",
                    json={"count": 2, "agent": "w", "wait": 5},
                )
                got["elapsed"] = time.monotonic() - t0
                got["body"] = r.json()

        t = threading.Thread(target=waiter)
        t.start()
        # the waiter is in its long poll once it waits for the experiment to change
        waiting = live.server.config.app.state.service.bus._changed
        deadline = time.monotonic() + 10
        while exp["id"] not in waiting and time.monotonic() < deadline:
            time.sleep(0.001)
        post(c, samples[1]["id"], 2.0)
        t.join(10)
        assert got["body"]["iteration"] == 1
        assert len(got["body"]["samples"]) == 2
        assert got["elapsed"] < 4


def test_trajectory_round_trip(client: httpx.Client) -> None:
    exp = create(client, n_per_iteration=2)
    samples = lease(client, exp["id"], 2)["samples"]
    traj = {"task": "quadratic", "dt": 0.1, "fields": ["phi"], "t": [0, 0.1], "rows": [[0], [1]]}
    post(client, samples[0]["id"], 1.0, trajectory=traj, metrics={"steps": 2})
    post(client, samples[1]["id"], 5.0)
    best = client.get(f"/api/experiments/{exp['id']}/trajectory", params={"iteration": 0})
    assert best.status_code == 200
    assert best.json()["trajectory"] == traj
    detail = client.get(f"/api/samples/{samples[0]['id']}").json()
    assert detail["metrics"] == {"steps": 2} and detail["has_trajectory"] is True
    none = client.get(f"/api/experiments/{exp['id']}/trajectory", params={"iteration": 1})
    assert none.status_code == 404


# -- bad input: always a 4xx that says what is wrong, never a 5xx --------------------------


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"eta0": [0.0]}, "one value per parameter"),
        ({"sigma0": [1.0, -1.0]}, "greater than 0"),
        ({"method": "sgd"}, "ephe-ab-mean"),
        ({"options": {"nonsense": 1}}, "nonsense"),
        ({"param_names": ["a", "a"]}, "unique"),
        ({"n_per_iteration": 1}, "greater than or equal to 2"),
        ({"task": "Bad Task!"}, "pattern"),
    ],
)
def test_bad_experiments_are_422_with_a_message(
    client: httpx.Client, change: dict[str, Any], needle: str
) -> None:
    r = client.post("/api/experiments", json=experiment_body(**change))
    assert r.status_code == 422
    assert needle in json.dumps(r.json())


def test_non_positive_return_is_refused_for_raw_return_methods(client: httpx.Client) -> None:
    exp = create(client, method="ephe")
    sid = lease(client, exp["id"], 1)["samples"][0]["id"]
    r = post(client, sid, 0.0)
    assert r.status_code == 422
    assert "strictly positive" in r.json()["detail"]
    assert post(client, sid, 0.5).status_code == 200
    ab = create(client, method="ephe-ab-mean")
    sid = lease(client, ab["id"], 1)["samples"][0]["id"]
    assert post(client, sid, -3.0).status_code == 200


def test_events_stream_leases_results_updates(live: ThreadServer) -> None:
    with httpx.Client(base_url=live.url, timeout=10) as c:
        exp = create(c, n_per_iteration=2)
        seen: list[tuple[str, dict[str, Any]]] = []
        import threading

        ready = threading.Event()

        def listen() -> None:
            with (
                httpx.Client(base_url=live.url, timeout=10) as c2,
                c2.stream("GET", "/api/events", params={"experiment": exp["id"]}) as stream,
            ):
                kind = None
                for line in stream.iter_lines():
                    if line.startswith(":"):  # the stream opens: subscribed
                        ready.set()
                    elif line.startswith("event:"):
                        kind = line.split(":", 1)[1].strip()
                    elif line.startswith("data:") and kind:
                        seen.append((kind, json.loads(line.split(":", 1)[1])))
                        if kind == "update":
                            return

        t = threading.Thread(target=listen, daemon=True)
        t.start()
        assert ready.wait(10)
        for s in lease(c, exp["id"], 2)["samples"]:
            post(c, s["id"], 1.0 + s["index"])
        t.join(10)
    kinds = [k for k, _ in seen]
    assert kinds == ["lease", "result", "result", "update"]
    update = seen[-1][1]["update"]
    assert update["iteration"] == 0 and update["returns"] == [1.0, 2.0]
    assert math.isclose(update["mean"], 1.5)


def test_many_results_in_one_request_are_judged_one_by_one(client: httpx.Client) -> None:
    exp = create(client, n_per_iteration=3)
    s = lease(client, exp["id"], 3)["samples"]
    assert post(client, s[0]["id"], 1.0).status_code == 200
    other = create(client, method="ephe")
    t = lease(client, other["id"], 1)["samples"][0]
    r = client.post(
        "/api/results",
        json={
            "results": [
                {"sample_id": s[0]["id"], "return": 1.0},  # the same again: counted once
                {"sample_id": s[1]["id"], "return": 2.0},
                {"sample_id": 10**9, "return": 2.0},  # no such sample
                {"sample_id": t["id"], "return": -1.0},  # raw-return method: must be > 0
                {"sample_id": s[2]["id"], "return": 4.0, "agent": "batcher"},
            ]
        },
    )
    assert r.status_code == 200
    items = r.json()["results"]
    assert [i["status"] for i in items] == [200, 200, 404, 422, 200]
    assert [i["accepted"] for i in items] == [True, True, False, False, True]
    assert items[4]["completed_iteration"] is True
    assert "strictly positive" in items[3]["detail"]
    history = client.get(f"/api/experiments/{exp['id']}/history").json()
    assert history[0]["returns"] == [1.0, 2.0, 4.0]
    late = client.post("/api/results", json={"results": [{"sample_id": s[1]["id"], "return": 9}]})
    assert late.json()["results"][0]["status"] == 409
    assert client.post("/api/results", json={"results": []}).status_code == 422
