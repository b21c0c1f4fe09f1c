"""Idempotency keys: a repeated create or lease is answered its first answer and makes nothing."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from server.errors import Invalid
from server.idempotency import KEEP_SECONDS, Answer, Answers, Keyed
from server.learner import ExperimentSpec, Learner
from server.store import Store
from tests.servers import experiment_body


def _create(client: httpx.Client, key: str | None, **changes: object) -> httpx.Response:
    headers = {} if key is None else {"Idempotency-Key": key}
    return client.post("/api/experiments", json=experiment_body(**changes), headers=headers)


def _count(client: httpx.Client) -> int:
    return len(client.get("/api/experiments").json())


def test_a_repeated_creation_is_answered_the_first_answer_and_creates_nothing(
    client: httpx.Client,
) -> None:
    first = _create(client, "k-1")
    again = _create(client, "k-1")
    assert first.status_code == again.status_code == 201
    assert again.content == first.content
    assert _count(client) == 1
    other = _create(client, "k-2")  # a new key is a new request
    assert other.status_code == 201 and other.json()["id"] != first.json()["id"]
    assert _create(client, None).status_code == 201  # and without a key, as before
    assert _count(client) == 3


def test_the_same_key_with_another_body_is_refused_and_changes_nothing(
    client: httpx.Client,
) -> None:
    first = _create(client, "k")
    refused = _create(client, "k", name="another")
    assert refused.status_code == 422
    assert "Idempotency-Key 'k' was sent with another request" in refused.json()["detail"]
    assert _count(client) == 1
    assert _create(client, "k").content == first.content  # the first answer is still kept
    exp = first.json()["id"]
    lease = client.post(
        f"/api/experiments/{exp}/samples", json={"agent": "w"}, headers={"Idempotency-Key": "k"}
    )
    assert lease.status_code == 422 and "POST /api/experiments" in lease.json()["detail"]


def test_a_repeated_lease_gets_the_same_samples_and_leases_nothing_more(
    client: httpx.Client,
) -> None:
    exp = _create(client, None).json()["id"]
    path = f"/api/experiments/{exp}/samples"
    lease = {"count": 2, "agent": "w"}
    first = client.post(path, json=lease, headers={"Idempotency-Key": "L1"})
    again = client.post(path, json=lease, headers={"Idempotency-Key": "L1"})
    assert first.status_code == again.status_code == 200 and again.content == first.content
    assert [s["index"] for s in first.json()["samples"]] == [0, 1]
    assert client.get(f"/api/experiments/{exp}").json()["progress"]["leased"] == 2
    fresh = client.post(path, json=lease, headers={"Idempotency-Key": "L2"}).json()
    assert [s["index"] for s in fresh["samples"]] == [2, 3]


def test_a_lease_that_leased_nothing_is_not_kept(client: httpx.Client) -> None:
    exp = _create(client, None).json()["id"]
    client.post(f"/api/experiments/{exp}/pause")
    path = f"/api/experiments/{exp}/samples"
    waited = client.post(path, json={"agent": "w"}, headers={"Idempotency-Key": "P"})
    assert waited.json()["next"] == "wait" and waited.headers["retry-after"] == "5"
    client.post(f"/api/experiments/{exp}/resume")
    # nothing was leased, so nothing was kept: the repeat is answered anew
    worked = client.post(path, json={"agent": "w"}, headers={"Idempotency-Key": "P"})
    assert worked.json()["next"] == "work" and len(worked.json()["samples"]) == 1


@pytest.mark.parametrize("key", [b"", b"x" * 256, b"with space", "naïve".encode()])
def test_a_malformed_key_is_a_422_naming_the_header(client: httpx.Client, key: bytes) -> None:
    r = client.post("/api/experiments", json=experiment_body(), headers={"Idempotency-Key": key})
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["header", "Idempotency-Key"]
    assert _count(client) == 0


class Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def _spec() -> ExperimentSpec:
    return ExperimentSpec.from_fields(experiment_body())


def _make(learner: Learner) -> tuple[Answer, bool]:
    view = learner.create_experiment(_spec())
    return Answer(201, str(view.row.id)), True


def test_a_record_expires_after_the_kept_time_and_is_pruned(tmp_path: Path) -> None:
    store, clock = Store.open(tmp_path / "s.sqlite3"), Clock()
    learner = Learner(store, clock=clock)
    answers = Answers(store, clock)
    keyed = Keyed.of("k", "POST /api/experiments", {"a": 1})
    assert answers.once(keyed, lambda: _make(learner)).body == "1"
    clock.now += KEEP_SECONDS - 1
    assert answers.once(keyed, lambda: _make(learner)).body == "1"
    clock.now += 2  # past the kept time: the key is a new request
    assert answers.once(keyed, lambda: _make(learner)).body == "2"
    assert answers.once(Keyed.of("j", "r", {}), lambda: _make(learner)).body == "3"
    clock.now += KEEP_SECONDS + 1
    answers.once(Keyed.of("i", "r", {}), lambda: _make(learner))
    with store.read() as r:
        keys = [k for (k,) in r.conn.execute("SELECT key FROM idempotency")]
    assert keys == ["i"]  # the expired records were pruned
    store.close()


def test_the_record_and_what_the_request_made_commit_together(tmp_path: Path) -> None:
    store, clock = Store.open(tmp_path / "s.sqlite3"), Clock()
    learner = Learner(store, clock=clock)
    answers = Answers(store, clock)
    keyed = Keyed.of("k", "POST /api/experiments", {})
    with pytest.raises(RuntimeError), store.group():
        answers.once(keyed, lambda: _make(learner))
        raise RuntimeError("the group's commit fails")
    with store.read() as r:
        assert r.conn.execute("SELECT COUNT(*) FROM idempotency").fetchone()[0] == 0
        assert r.experiments() == []
    with store.group():
        assert answers.once(keyed, lambda: _make(learner)).body == "1"
    with store.read() as r:
        assert r.idempotent_answer("k", 0.0) is not None and len(r.experiments()) == 1
    store.close()


def test_another_body_under_a_kept_key_raises_invalid(tmp_path: Path) -> None:
    store, clock = Store.open(tmp_path / "s.sqlite3"), Clock()
    learner = Learner(store, clock=clock)
    answers = Answers(store, clock)
    answers.once(Keyed.of("k", "r", {"a": 1}), lambda: _make(learner))
    with pytest.raises(Invalid, match="another request"):
        answers.once(Keyed.of("k", "r", {"a": 2}), lambda: _make(learner))
    store.close()
