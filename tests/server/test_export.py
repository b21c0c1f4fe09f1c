"""The export of an experiment, over real HTTP on loopback: every sample and update, CSV and
JSON Lines, streamed a page at a time off the event loop."""

from __future__ import annotations

import csv
import io
import json
import threading
from typing import Any

import httpx
import pytest

from server import export as export_module
from server.store import Reader
from tests.servers import experiment_body


def run(client: httpx.Client, iterations: int, n: int = 4, **overrides: Any) -> int:
    """An experiment with ``iterations`` finished iterations (return = 10·iteration + index)
    and one sample of the next leased to ``late``."""
    r = client.post("/api/experiments", json=experiment_body(n_per_iteration=n, **overrides))
    eid: int = r.json()["id"]
    for it in range(iterations):
        samples = client.post(
            f"/api/experiments/{eid}/samples", json={"count": n, "agent": f"w{it % 2}"}
        ).json()["samples"]
        for s in samples:
            body = {"return": 10.0 * it + s["index"], "metrics": {"steps": s["index"]}}
            assert client.post(f"/api/samples/{s['id']}/result", json=body).status_code == 200
    client.post(f"/api/experiments/{eid}/samples", json={"count": 1, "agent": "late"})
    return eid


def csv_rows(r: httpx.Response) -> list[dict[str, str]]:
    assert r.status_code == 200, r.text
    return list(csv.DictReader(io.StringIO(r.text)))


def test_csv_of_samples_has_every_sample_with_its_theta_by_name(client: httpx.Client) -> None:
    eid = run(client, 2, param_names=["k_p", "k_d"])
    r = client.get(f"/api/experiments/{eid}/export", params={"format": "csv"})
    assert r.headers["content-type"].startswith("text/csv")
    assert r.headers["content-disposition"] == (
        f'attachment; filename="experiment-{eid}-samples.csv"'
    )
    rows = csv_rows(r)
    assert len(rows) == 12  # two finished iterations and the third's draw
    assert list(rows[0])[-2:] == ["theta.k_p", "theta.k_d"]
    for it in range(3):
        api = client.get(f"/api/experiments/{eid}/samples", params={"iteration": it}).json()
        for s, row in zip(api["samples"], rows[4 * it : 4 * it + 4], strict=True):
            assert (int(row["sample_id"]), int(row["iteration"]), int(row["index"])) == (
                s["id"],
                it,
                s["index"],
            )
            assert [float(row["theta.k_p"]), float(row["theta.k_d"])] == s["theta"]
    first = rows[1]
    assert (float(first["return"]), first["agent"], first["status"]) == (1.0, "w0", "answered")
    assert json.loads(first["metrics"]) == {"steps": 1}
    assert float(first["answered_at"]) >= float(first["leased_at"]) > 0
    assert [r["completed_iteration"] for r in rows[:4]].count("true") == 1
    assert (rows[8]["status"], rows[8]["lease_agent"], rows[8]["return"]) == ("leased", "late", "")
    assert rows[9]["status"] == "free" and rows[9]["lease_count"] == "0"


def test_csv_of_updates_matches_the_history(client: httpx.Client) -> None:
    eid = run(client, 3, param_names=["a", "b"])
    r = client.get(f"/api/experiments/{eid}/export", params={"table": "updates"})
    assert 'filename="experiment-' in r.headers["content-disposition"]
    rows = csv_rows(r)
    history = client.get(f"/api/experiments/{eid}/history").json()
    assert len(rows) == len(history) == 3
    for row, h in zip(rows, history, strict=True):
        assert int(row["iteration"]) == h["iteration"]
        assert [float(row["eta.a"]), float(row["eta.b"])] == h["eta"]
        assert [float(row["sigma.a"]), float(row["sigma.b"])] == h["sigma"]
        assert float(row["mean"]) == h["mean"] and int(row["discarded"]) == h["discarded"]
        assert int(row["n"]) == 4
        assert (row["baseline"] == "") == (h["baseline"] is None)


def test_jsonl_carries_the_experiment_then_samples_then_updates(client: httpx.Client) -> None:
    eid = run(client, 2, tags=["x"], note="why")
    r = client.get(f"/api/experiments/{eid}/export", params={"format": "jsonl"})
    assert r.status_code == 200
    assert r.headers["content-disposition"] == f'attachment; filename="experiment-{eid}.jsonl"'
    lines = [json.loads(line) for line in r.text.splitlines()]
    kinds = [line["record"] for line in lines]
    assert kinds == ["experiment"] + ["sample"] * 12 + ["update"] * 2
    head = lines[0]
    assert (head["id"], head["tags"], head["note"], head["param_names"]) == (
        eid,
        ["x"],
        "why",
        ["a", "b"],
    )
    sample = lines[2]
    assert set(sample["theta"]) == {"a", "b"} and sample["metrics"] == {"steps": 1}
    update = lines[-1]
    history = client.get(f"/api/experiments/{eid}/history").json()[-1]
    assert update["eta"] == dict(zip(["a", "b"], history["eta"], strict=True))
    assert update["returns"] == history["returns"] and update["weights"] == history["weights"]
    only = client.get(
        f"/api/experiments/{eid}/export", params={"format": "jsonl", "table": "updates"}
    )
    assert [json.loads(x)["record"] for x in only.text.splitlines()] == [
        "experiment",
        "update",
        "update",
    ]


def test_bad_export_requests_are_4xx(client: httpx.Client) -> None:
    assert client.get("/api/experiments/999/export").status_code == 404
    eid = run(client, 0)
    assert (
        client.get(f"/api/experiments/{eid}/export", params={"format": "xlsx"}).status_code == 422
    )
    r = client.get(f"/api/experiments/{eid}/export", params={"table": "rejected"})
    assert r.status_code == 422


def test_a_long_export_is_read_in_pages(
    client: httpx.Client, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With pages of 3 samples the export reads 5 pages (and one empty) for 12 samples, and
    loses or repeats none at the page boundaries."""
    eid = run(client, 2)
    monkeypatch.setattr(export_module, "PAGE_VALUES", 6)  # 2 parameters: 3 samples a page
    pages: list[int] = []
    original = Reader.export_samples

    def counted(self: Reader, *args: Any) -> Any:
        page = original(self, *args)
        pages.append(len(page))
        return page

    monkeypatch.setattr(Reader, "export_samples", counted)
    rows = csv_rows(client.get(f"/api/experiments/{eid}/export"))
    assert pages == [3, 3, 3, 3, 0]
    assert [(int(r["iteration"]), int(r["index"])) for r in rows] == [
        (it, i) for it in range(3) for i in range(4)
    ]


def test_a_page_being_read_does_not_hold_up_other_requests(
    client: httpx.Client, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The export's page reads run off the event loop: while one is held, the server answers."""
    eid = run(client, 1)
    entered, release = threading.Event(), threading.Event()
    original = Reader.export_samples

    def held(self: Reader, *args: Any) -> Any:
        entered.set()
        assert release.wait(10), "never released"
        return original(self, *args)

    monkeypatch.setattr(Reader, "export_samples", held)
    body: list[bytes] = []

    def download() -> None:
        with httpx.Client(base_url=str(client.base_url), timeout=20) as other:
            body.append(other.get(f"/api/experiments/{eid}/export").content)

    thread = threading.Thread(target=download)
    thread.start()
    try:
        assert entered.wait(10)
        assert client.get(f"/api/experiments/{eid}", timeout=5).status_code == 200
    finally:
        release.set()
        thread.join(20)
    assert body and len(body[0].decode().splitlines()) == 1 + 8
