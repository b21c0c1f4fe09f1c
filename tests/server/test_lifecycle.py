"""Labels, list filters and pages, archive and delete, over real HTTP on loopback."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import httpx
import pytest

from server.errors import Conflict
from server.learner import ExperimentSpec, Learner
from server.lifecycle import Lifecycle
from server.store import Store
from tests.server.test_http_contract import create, lease
from tests.servers import experiment_body


def ids(r: httpx.Response) -> list[int]:
    assert r.status_code == 200, r.text
    return [e["id"] for e in r.json()]


def test_labels_are_set_at_creation_and_changed_by_patch(client: httpx.Client) -> None:
    exp = create(client, tags=["arm-a", "v2"], note="first try")
    assert (exp["tags"], exp["note"], exp["archived_at"]) == (["arm-a", "v2"], "first try", None)
    plain = create(client)
    assert (plain["tags"], plain["note"]) == ([], "")
    r = client.patch(f"/api/experiments/{exp['id']}", json={"tags": ["b"], "note": "seen: ok"})
    assert r.status_code == 200, r.text
    assert (r.json()["name"], r.json()["tags"], r.json()["note"]) == ("test", ["b"], "seen: ok")
    r = client.patch(f"/api/experiments/{exp['id']}", json={"name": "renamed"})
    assert (r.json()["name"], r.json()["tags"]) == ("renamed", ["b"])
    got = client.get(f"/api/experiments/{exp['id']}").json()
    assert (got["name"], got["tags"], got["note"]) == ("renamed", ["b"], "seen: ok")


def test_bad_labels_are_422_and_change_nothing(client: httpx.Client) -> None:
    exp = create(client, tags=["keep"])
    for body in (
        {"tags": ["has space"]},
        {"tags": ["x" * 33]},
        {"tags": ["a", "a"]},
        {"tags": [str(i) for i in range(17)]},
        {"name": ""},
        {"note": "x" * 4001},
        {"colour": "red"},
    ):
        r = client.patch(f"/api/experiments/{exp['id']}", json=body)
        assert r.status_code == 422, (body, r.text)
    assert client.get(f"/api/experiments/{exp['id']}").json()["tags"] == ["keep"]
    bad = client.post("/api/experiments", json=experiment_body(tags=['quo"te']))
    assert bad.status_code == 422
    assert client.patch("/api/experiments/999", json={"note": "x"}).status_code == 404


def test_list_filters(client: httpx.Client) -> None:
    a = create(client, name="Swing up", tags=["pend", "v1"], task="pendulum")["id"]
    b = create(client, name="cart", tags=["v1"], note="long Swing", task="cartpole")["id"]
    c = create(client, name="other", method="pgpe", task="cartpole")["id"]
    client.post(f"/api/experiments/{c}/pause")
    get = lambda **p: ids(client.get("/api/experiments", params=p))  # noqa: E731
    assert get() == [a, b, c]
    assert get(task="cartpole") == [b, c]
    assert get(method="pgpe") == [c]
    assert get(status="paused") == [c]
    assert get(tag="v1") == [a, b]
    assert get(tag=["v1", "pend"]) == [a]
    # a tag is matched whole: "v" is no tag of any
    assert get(tag="v") == []
    assert get(q="swing") == [a, b]
    assert get(q="SWING", task="pendulum") == [a]
    assert client.get("/api/experiments", params={"tag": "a b"}).status_code == 422
    assert client.get("/api/experiments", params={"archived": "maybe"}).status_code == 422


def test_pages_carry_the_total_and_the_next_cursor(client: httpx.Client) -> None:
    made = [create(client, tags=["t"] if i % 2 else [])["id"] for i in range(7)]
    r = client.get("/api/experiments")
    assert ids(r) == made and r.headers["X-Total-Count"] == "7"
    assert "X-Next-Cursor" not in r.headers
    seen: list[int] = []
    params: dict[str, Any] = {"limit": 3}
    pages = 0
    while True:
        r = client.get("/api/experiments", params=params)
        assert r.headers["X-Total-Count"] == "7"
        seen += ids(r)
        pages += 1
        if "X-Next-Cursor" not in r.headers:
            break
        assert r.headers["Link"].endswith('; rel="next"')
        params["cursor"] = int(r.headers["X-Next-Cursor"])
    assert seen == made and pages == 3
    # the Link keeps the filters
    r = client.get("/api/experiments", params={"tag": "t", "limit": 2})
    assert ids(r) == made[1:4:2] and r.headers["X-Total-Count"] == "3"
    link = r.headers["Link"].split(">")[0].lstrip("<")
    assert ids(client.get(link)) == [made[5]]


def test_archive_hides_stops_leases_keeps_results_and_unarchive_restores(
    client: httpx.Client,
) -> None:
    exp = create(client, n_per_iteration=4)
    eid = exp["id"]
    held = lease(client, eid, 2)["samples"]
    r = client.post(f"/api/experiments/{eid}/archive")
    assert r.status_code == 200 and r.json()["archived_at"] is not None
    assert r.json()["status"] == "running"
    first = r.json()["archived_at"]
    assert ids(client.get("/api/experiments")) == []
    assert ids(client.get("/api/experiments", params={"archived": "only"})) == [eid]
    assert ids(client.get("/api/experiments", params={"archived": "include"})) == [eid]
    answer = lease(client, eid, 2)
    assert (answer["next"], answer["samples"]) == ("stop", [])
    # a result of a lease already out is accepted and counted
    r = client.post(f"/api/samples/{held[0]['id']}/result", json={"return": 1.0})
    assert r.status_code == 200 and r.json()["accepted"] is True
    assert client.post(f"/api/experiments/{eid}/archive").json()["archived_at"] == first
    back = client.post(f"/api/experiments/{eid}/unarchive")
    assert back.status_code == 200 and back.json()["archived_at"] is None
    assert back.json()["progress"]["answered"] == 1
    assert ids(client.get("/api/experiments")) == [eid]
    assert lease(client, eid, 2)["next"] == "work"
    assert client.post("/api/experiments/999/archive").status_code == 404


def test_delete_is_refused_while_leases_live_unless_forced(client: httpx.Client) -> None:
    keep = create(client)["id"]
    eid = create(client)["id"]
    sample = lease(client, eid, 1, agent="robot-7")["samples"][0]
    r = client.delete(f"/api/experiments/{eid}")
    assert r.status_code == 409
    assert "robot-7" in r.json()["detail"] and "force=true" in r.json()["detail"]
    assert client.get(f"/api/experiments/{eid}").status_code == 200
    r = client.delete(f"/api/experiments/{eid}", params={"force": "true"})
    assert r.status_code == 200, r.text
    assert r.json()["live_leases"] == {"robot-7": 1}
    assert r.json()["removed"]["samples"] == 4 and r.json()["removed"]["experiments"] == 1
    assert client.get(f"/api/experiments/{eid}").status_code == 404
    assert ids(client.get("/api/experiments", params={"archived": "include"})) == [keep]
    # the result of a removed lease is refused plainly: the sample is gone
    late = client.post(f"/api/samples/{sample['id']}/result", json={"return": 1.0})
    assert late.status_code == 404
    assert client.delete(f"/api/experiments/{eid}").status_code == 404
    # an experiment without live leases goes at once, with its updates and refused results
    for s in lease(client, keep, 4)["samples"]:
        client.post(f"/api/samples/{s['id']}/result", json={"return": 1.0})
    r = client.delete(f"/api/experiments/{keep}")
    assert r.status_code == 200 and r.json()["removed"]["updates"] == 1
    assert r.json()["removed"]["samples"] == 8


def test_changes_are_published_after_their_commit_only(tmp_path: Path) -> None:
    events: list[tuple[str, dict[str, Any]]] = []
    store = Store.open(tmp_path / "s.sqlite3")
    learner = Learner(store, publish=lambda kind, data: events.append((kind, data)))
    life = Lifecycle(learner)
    spec = ExperimentSpec.from_fields(experiment_body())
    eid = learner.create_experiment(spec).row.id
    learner.lease(eid, 1, "a")
    events.clear()
    life.label(eid, {"note": "n"})
    life.archive(eid, True)
    life.archive(eid, True)  # no change, no event
    with pytest.raises(Conflict):
        life.delete(eid)
    changes = [d["change"] for k, d in events if k == "experiment"]
    assert changes == ["labels", "archived"]
    life.delete(eid, force=True)
    assert events[-1] == ("experiment", {"experiment_id": eid, "change": "deleted"})
    store.close()


def test_a_delete_that_fails_half_way_removes_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The rows of an experiment go in one transaction: a failure after some are deleted
    leaves every one of them."""
    from server.store import Writer

    store = Store.open(tmp_path / "s.sqlite3")
    learner = Learner(store)
    eid = learner.create_experiment(ExperimentSpec.from_fields(experiment_body())).row.id
    original = Writer.delete_experiment

    def half(self: Writer, experiment_id: int) -> dict[str, int]:
        original(self, experiment_id)
        raise RuntimeError("the disk went away")

    monkeypatch.setattr(Writer, "delete_experiment", half)
    with pytest.raises(RuntimeError):
        Lifecycle(learner).delete(eid)
    with store.read() as r:
        assert r.experiment(eid) is not None
        assert len(r.samples(eid, 0)) == 4
    store.close()
