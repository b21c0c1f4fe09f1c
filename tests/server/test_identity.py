"""The store's identity: leases carry it, and a result from another store or experiment is
refused with 409 naming both values (a journal replayed against a replaced database)."""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Any

import httpx

from server.store import Store
from server.store.schema import MIGRATIONS
from tests.servers import experiment_body

#: the routes' tests run on either store (tests/server/conftest.py); a file's are SQLite's
STORES = ("sqlite", "postgresql")


def lease(client: httpx.Client, eid: int, count: int = 1) -> dict[str, Any]:
    r = client.post(f"/api/experiments/{eid}/samples", json={"count": count, "agent": "a"})
    assert r.status_code == 200, r.text
    return r.json()  # type: ignore[no-any-return]


def test_a_store_id_is_made_once_per_file_and_kept(tmp_path: Path) -> None:
    first = Store.open(tmp_path / "a.sqlite3")
    other = Store.open(tmp_path / "b.sqlite3")
    assert len(first.store_id) == 32 and first.store_id != other.store_id
    kept = first.store_id
    first.close()
    other.close()
    again = Store.open(tmp_path / "a.sqlite3")
    assert again.store_id == kept
    again.close()


def test_a_file_of_the_first_schema_gets_an_identity_on_upgrade(tmp_path: Path) -> None:
    db = tmp_path / "old.sqlite3"
    conn = sqlite3.connect(db)
    conn.execute(
        "CREATE TABLE schema_migrations (version INTEGER PRIMARY KEY, name TEXT NOT NULL, "
        "applied_at REAL NOT NULL)"
    )
    version, name, sql = MIGRATIONS[0]
    conn.executescript(sql)
    conn.execute("INSERT INTO schema_migrations VALUES (?, ?, 0)", (version, name))
    conn.commit()
    conn.close()
    store = Store.open(db)
    assert len(store.store_id) == 32
    assert store.schema_version() == MIGRATIONS[-1][0]
    store.close()


def test_leases_and_info_carry_the_store_id(client: httpx.Client) -> None:
    info = client.get("/api/info").json()
    assert set(info) >= {"store_id", "version", "schema_version"}
    eid = client.post("/api/experiments", json=experiment_body()).json()["id"]
    answer = lease(client, eid, 2)
    assert answer["store_id"] == info["store_id"]
    for s in answer["samples"]:
        assert (s["experiment_id"], s["store_id"]) == (eid, info["store_id"])
    renewed = client.post(f"/api/samples/{answer['samples'][0]['id']}/lease", json={"agent": "a"})
    assert renewed.json()["store_id"] == info["store_id"]
    assert renewed.json()["experiment_id"] == eid


def test_a_result_from_another_store_is_409_naming_both(client: httpx.Client) -> None:
    eid = client.post("/api/experiments", json=experiment_body()).json()["id"]
    s = lease(client, eid)["samples"][0]
    mine = s["store_id"]
    body = {"return": 1.0, "store_id": "0" * 32, "experiment_id": eid}
    r = client.post(f"/api/samples/{s['id']}/result", json=body)
    assert r.status_code == 409
    assert "0" * 32 in r.json()["detail"] and mine in r.json()["detail"]
    batch = client.post("/api/results", json={"results": [{"sample_id": s["id"], **body}]})
    assert batch.json()["results"][0]["status"] == 409
    # nothing was taken, and the sample id of the other store is not recorded here
    assert client.get(f"/api/samples/{s['id']}").json()["status"] == "leased"
    assert client.get(f"/api/experiments/{eid}/rejected").json() == []
    ok = {"return": 1.0, "store_id": mine, "experiment_id": eid}
    assert client.post(f"/api/samples/{s['id']}/result", json=ok).status_code == 200


def test_a_result_for_another_experiment_is_409_naming_both(client: httpx.Client) -> None:
    first = client.post("/api/experiments", json=experiment_body()).json()["id"]
    second = client.post("/api/experiments", json=experiment_body()).json()["id"]
    s = lease(client, second)["samples"][0]
    wrong = {"return": 2.0, "experiment_id": first}
    r = client.post(f"/api/samples/{s['id']}/result", json=wrong)
    assert r.status_code == 409
    detail = r.json()["detail"]
    assert f"experiment {first}" in detail and f"experiment {second}" in detail
    batch = client.post("/api/results", json={"results": [{"sample_id": s["id"], **wrong}]})
    assert batch.json()["results"][0]["status"] == 409
    assert client.get(f"/api/samples/{s['id']}").json()["status"] == "leased"
    rejected = client.get(f"/api/experiments/{second}/rejected").json()
    assert [x["return"] for x in rejected] == [2.0, 2.0]  # kept on record, not used
