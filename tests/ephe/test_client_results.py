"""The client's labels, list pages, archive, delete, export and DataFrames, over real HTTP on
loopback."""

from __future__ import annotations

import io
import json
import math
import sys
from collections.abc import Iterator

import pytest

from ephe.client import LearnerClient, RetryPolicy, ServerError
from ephe.client.frame import samples_frame, updates_frame
from ephe.contract import experiment_body
from tests.servers import ThreadServer


@pytest.fixture
def api(live: ThreadServer) -> Iterator[LearnerClient]:
    with LearnerClient(live.url, retry=RetryPolicy(budget=0.0)) as c:
        yield c


def make(api: LearnerClient, name: str = "c", **labels: object) -> int:
    body = experiment_body(
        name=name,
        task="quadratic",
        method="ephe-ab-mean",
        param_names=["k_p", "k_d"],
        eta0=[0.0, 0.0],
        sigma0=[1.0, 1.0],
        n_per_iteration=4,
        seed=7,
        **labels,  # type: ignore[arg-type]
    )
    return api.create_experiment(body)["id"]


def finish_iterations(api: LearnerClient, eid: int, iterations: int) -> None:
    for it in range(iterations):
        for s in api.lease(eid, 4, "w")["samples"]:
            api.post_result(s["id"], 10.0 * it + s["index"], metrics={"steps": 3})


def test_labels_pages_archive_and_delete(api: LearnerClient) -> None:
    a = make(api, "a", tags=["x"], note="first")
    b = make(api, "b")
    c = make(api, "c", tags=["x"])
    assert api.experiment(a)["tags"] == ["x"] and api.experiment(a)["note"] == "first"
    labelled = api.label(b, tags=["x", "y"], note="now tagged")
    assert (labelled["name"], labelled["tags"], labelled["note"]) == ("b", ["x", "y"], "now tagged")
    page = api.experiment_page(tags=["x"], limit=2)
    assert [e["id"] for e in page.experiments] == [a, b] and page.total == 3
    assert page.next_cursor == b
    assert [e["id"] for e in api.iter_experiments(page_size=1, tags=["x"])] == [a, b, c]
    assert [e["id"] for e in api.experiment_page(q="TAGGED").experiments] == [b]
    api.archive(c)
    assert [e["id"] for e in api.experiments()] == [a, b]  # today's call: archived hidden
    assert [e["id"] for e in api.experiment_page(archived="only").experiments] == [c]
    assert api.unarchive(c)["archived_at"] is None
    api.lease(c, 1, "robot")
    with pytest.raises(ServerError) as refused:
        api.delete_experiment(c)
    assert refused.value.status == 409 and "robot" in refused.value.detail
    gone = api.delete_experiment(c, force=True)
    assert gone["live_leases"] == {"robot": 1} and gone["removed"]["experiments"] == 1
    with pytest.raises(ServerError) as missing:
        api.experiment(c)
    assert missing.value.status == 404


def test_export_streams_into_a_file(api: LearnerClient) -> None:
    eid = make(api)
    finish_iterations(api, eid, 2)
    out = io.BytesIO()
    written = api.export(eid, out, format="jsonl")
    lines = out.getvalue().decode().splitlines()
    assert written == len(out.getvalue()) and len(lines) == 1 + 12 + 2
    assert json.loads(lines[-1])["record"] == "update"
    with pytest.raises(ServerError) as missing:
        api.export(999, io.BytesIO())
    assert missing.value.status == 404


def test_frames_of_samples_and_updates(api: LearnerClient) -> None:
    eid = make(api)
    finish_iterations(api, eid, 2)
    samples = samples_frame(api, eid)
    assert len(samples) == 12
    assert {"theta.k_p", "theta.k_d", "return", "agent", "status"} <= set(samples.columns)
    answered = samples[samples["status"] == "answered"]
    assert sorted(answered["return"]) == sorted(10.0 * it + i for it in range(2) for i in range(4))
    assert answered["metrics"].tolist() == [{"steps": 3}] * 8
    assert math.isnan(samples["return"].iloc[-1]) and samples["metrics"].iloc[-1] is None
    assert samples["completed_iteration"].dtype == bool
    api_thetas = [s["theta"] for s in api.samples(eid, iteration=0)["samples"]]
    assert samples[["theta.k_p", "theta.k_d"]].iloc[:4].values.tolist() == api_thetas
    updates = updates_frame(api, eid)
    history = api.history(eid)
    assert updates["iteration"].tolist() == [0, 1]
    assert updates[["eta.k_p", "eta.k_d"]].values.tolist() == [h["eta"] for h in history]
    assert updates["mean"].tolist() == [h["mean"] for h in history]


def test_frames_without_pandas_name_the_extra(
    api: LearnerClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas now raises ImportError
    with pytest.raises(ImportError, match=r"ephe-lab\[frames\]"):
        samples_frame(api, 1)
