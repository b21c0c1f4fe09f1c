"""A journal posts only into the store and experiment its episodes ran for (issue 11, item 2)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from agent.bridge.journal import ACCEPTED, FINISHED, REFUSED, Journal
from agent.bridge.replay import replay, server_store
from agent.tasks import get_task
from ephe.client import LearnerClient, ServerError
from tests import loopback
from tests.servers import ThreadServer


def record(
    key: str, sample_id: int, experiment_id: int | None, store_id: str | None
) -> dict[str, Any]:
    return {
        "key": key,
        "status": FINISHED,
        "sample_id": sample_id,
        "experiment_id": experiment_id,
        "store_id": store_id,
        "return": 5.0,
        "metrics": {},
        "trajectory": None,
        "agent": "bridge-a",
    }


class StoreClient:
    """A server with a store id, refusing (409) a result for another experiment."""

    def __init__(self, store_id: str, experiments: dict[int, int]) -> None:
        self.store_id = store_id
        self.experiments = experiments  # sample id → experiment id
        self.posts: list[dict[str, Any]] = []

    def info(self) -> dict[str, str]:
        return {"store_id": self.store_id, "version": "x"}

    def post_result(self, sample_id: int, ret: float, **kw: Any) -> dict[str, Any]:
        self.posts.append({"sample_id": sample_id, **kw})
        if kw.get("experiment_id") != self.experiments[sample_id]:
            raise ServerError(
                409,
                f"sample {sample_id} belongs to experiment "
                f"{self.experiments[sample_id]}, not {kw.get('experiment_id')}",
                request="POST",
            )
        return {"accepted": True}


def acks(journal: Journal) -> dict[str, dict[str, Any]]:
    return {r["key"]: r for r in journal.records() if r["kind"] == "ack"}


def test_an_episode_from_another_store_stays_pending_and_is_named(tmp_path: Path) -> None:
    j = Journal(tmp_path / "j.jsonl")
    j.episode(record("old", 11, 1, "store-A"))
    client = StoreClient("store-B", {11: 2})
    said: list[str] = []
    store = server_store(client)
    assert store == "store-B"
    replay(j, client, "bridge-a", said.append, store)
    assert client.posts == [] and [r["key"] for r in j.pending()] == ["old"]
    assert "store store-A" in said[0] and "this server is store store-B" in said[0]
    assert "kept in the journal, not posted" in said[0]


def test_the_server_is_told_the_store_and_experiment_and_its_refusal_is_kept(
    tmp_path: Path,
) -> None:
    j = Journal(tmp_path / "j.jsonl")
    j.episode(record("wrong", 11, 1, "store-B"))
    j.episode(record("right", 12, 2, "store-B"))
    j.episode(record("older", 13, 2, None))  # journaled against a server without a store id
    client = StoreClient("store-B", {11: 2, 12: 2, 13: 2})
    said: list[str] = []
    replay(j, client, "bridge-a", said.append, "store-B")
    assert [(p["sample_id"], p.get("store_id"), p["experiment_id"]) for p in client.posts] == [
        (11, "store-B", 1),
        (12, "store-B", 2),
        (13, None, 2),
    ]
    a = acks(j)
    assert a["wrong"]["outcome"] == REFUSED and "belongs to experiment 2" in a["wrong"]["detail"]
    assert a["right"]["outcome"] == ACCEPTED and a["older"]["outcome"] == ACCEPTED
    assert any("refused" in s and "stays in the journal" in s for s in said)
    # the refused episode is still on record
    assert {r["key"] for r in j.records() if r["kind"] == "episode"} == {"wrong", "right", "older"}


def create(url: str) -> int:
    task = get_task("cartpole")
    body = task.defaults.experiment_body("ephe-ab-mean")
    r = loopback.post(f"{url}/api/experiments", json=body, timeout=10)
    assert r.status_code == 201, r.text
    return int(r.json()["id"])


def test_a_journal_line_for_another_experiments_sample_is_not_posted(
    live: ThreadServer, tmp_path: Path
) -> None:
    # the case: a journal line for sample S with experiment 1, S belonging to experiment 2
    first, second = create(live.url), create(live.url)
    with LearnerClient(live.url) as client:
        sample = client.lease(second, 1, "bridge-a")["samples"][0]
        j = Journal(tmp_path / "j.jsonl")
        j.episode(record("stale", int(sample["id"]), first, None))
        said: list[str] = []
        replay(j, client, "bridge-a", said.append, server_store(client))
        detail = client.sample(int(sample["id"]))
    assert detail["status"] != "answered" and detail["return"] is None
    ack = acks(j)["stale"]
    assert ack["outcome"] == REFUSED and f"experiment {first}" in str(ack["detail"]), said
    assert any(f"experiment {second}" in s for s in said), said
