"""The dashboard's lab state follows labels, archiving and deletion on a real server."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace

import httpx
import pytest

from ephe.client import LearnerClient
from tests.servers import ThreadServer, experiment_body
from tests.web.handmade import answer_iterations
from tests.web.test_feed import FAST, wait_for
from web.feed import Feed
from web.html import experiments_table
from web.model import LabState
from web.panels.labels import labels_html, parse_tags
from web.records import parse_experiment
from web.view_state import ViewState


def experiment_json() -> dict[str, object]:
    return {
        **experiment_body(),
        "id": 1,
        "status": "running",
        "iteration": 0,
        "eta": [0.0, 0.0],
        "sigma": [1.0, 1.0],
    }


@pytest.fixture
def followed(live: ThreadServer) -> Iterator[LabState]:
    state = LabState()
    # refresh_every: long, so only the events can bring the changes in time
    feed = Feed(LearnerClient(live.url), state, backoff=FAST, refresh_every=600).start()
    try:
        yield state
    finally:
        feed.stop()
        feed.api.close()


def test_labels_archive_and_delete_reach_the_dashboard(
    live: ThreadServer, client: httpx.Client, followed: LabState
) -> None:
    a = client.post("/api/experiments", json=experiment_body(tags=["x"])).json()["id"]
    b = client.post("/api/experiments", json=experiment_body()).json()["id"]
    wait_for(lambda: {e.id for e in followed.experiments()} == {a, b})
    held = followed.experiment(a)
    assert held is not None and held.tags == ("x",)
    client.patch(f"/api/experiments/{a}", json={"tags": ["y"], "note": "n"})
    wait_for(lambda: (e := followed.experiment(a)) is not None and e.tags == ("y",))
    out = client.post(f"/api/experiments/{a}/samples", json={"count": 4, "agent": "w"}).json()
    client.post(f"/api/experiments/{a}/archive")
    # held, marked archived: a view lists it only when asked (test_views_list_archived_...)
    wait_for(lambda: (e := followed.experiment(a)) is not None and e.archived)
    # the results of its leases out (an update among them) still reach its history
    for s in out["samples"]:
        client.post(f"/api/samples/{s['id']}/result", json={"return": 1.0})
    answer_iterations(live.url, b, 1)  # events of another experiment, after a's
    wait_for(lambda: followed.history_length(b) == 1 and followed.history_length(a) == 1)
    assert (e := followed.experiment(a)) is not None and e.archived
    client.post(f"/api/experiments/{a}/unarchive")
    wait_for(lambda: (e := followed.experiment(a)) is not None and not e.archived)
    client.delete(f"/api/experiments/{b}")
    wait_for(lambda: followed.experiment(b) is None)
    assert [e.id for e in followed.experiments()] == [a]


def test_tags_as_typed_and_labels_shown_escaped() -> None:
    assert parse_tags(" a, b  c,,a ") == ["a", "b", "c"]
    assert parse_tags("") == []
    assert "No experiment in focus" in labels_html(None)
    e = replace(parse_experiment(experiment_json()), tags=("a<b",), note="x & y\nz")
    shown = labels_html(e)
    assert "a&lt;b" in shown and "x &amp; y<br>z" in shown and "a<b" not in shown


def test_views_list_archived_experiments_only_when_asked(
    live: ThreadServer, client: httpx.Client, followed: LabState
) -> None:
    a = client.post("/api/experiments", json=experiment_body(name="kept")).json()["id"]
    b = client.post("/api/experiments", json=experiment_body(name="old")).json()["id"]
    client.post(f"/api/experiments/{b}/archive")
    # a dashboard started after the archive holds it too (the catch-up lists archived ones)
    late = LabState()
    feed = Feed(LearnerClient(live.url), late, backoff=FAST, refresh_every=600).start()
    try:
        for state in (followed, late):
            wait_for(lambda s=state: (e := s.experiment(b)) is not None and e.archived)
            view = ViewState(state, wake=lambda: None)
            assert [e.id for e in view.listed()] == [a]
            view.default_selection()
            assert (view.selected, view.focus) == ([a], a)
            view.show_archived = True
            assert [e.id for e in view.listed()] == [a, b]
            table = experiments_table(view.listed(), {}, None, 0.0)
            assert table.count('data-testid="archived"') == 1
            marked = table.index('data-testid="archived"')  # in b's row (newest first)
            assert table.index(f'data-experiment="{b}"') < marked
            assert marked < table.index(f'data-experiment="{a}"')
    finally:
        feed.stop()
        feed.api.close()


def test_an_archived_experiments_history_is_read_only_when_a_view_asks(
    live: ThreadServer, client: httpx.Client
) -> None:
    a = client.post("/api/experiments", json=experiment_body(name="kept")).json()["id"]
    b = client.post("/api/experiments", json=experiment_body(name="old")).json()["id"]
    answer_iterations(live.url, a, 2)
    answer_iterations(live.url, b, 3)
    client.post(f"/api/experiments/{b}/archive")
    state = LabState()
    feed = Feed(LearnerClient(live.url), state, backoff=FAST, refresh_every=600).start()
    try:
        wait_for(lambda: feed.catch_ups >= 1)
        # held and listed on request, but its history not read: nobody looks at it yet
        held = state.experiment(b)
        assert held is not None and held.archived and held.iteration == 3
        assert (state.history_length(a), state.history_length(b)) == (2, 0)
        view = ViewState(state, wake=lambda: None)
        view.show_archived = False
        assert state.history_length(b) == 0
        view.show_archived = True  # the panel's toggle: the feed reads it at once
        wait_for(lambda: state.history_length(b) == 3, timeout=10.0)
        assert [r.iteration for r in state.history(b)] == [0, 1, 2]
    finally:
        feed.stop()
        feed.api.close()


def test_a_callback_for_archived_experiments_runs_once_whenever_it_is_registered() -> None:
    state = LabState()
    calls: list[str] = []
    state.when_archived_wanted(lambda: calls.append("early"))
    e = parse_experiment(experiment_json())
    archived = replace(e, archived=True)
    assert state.history_wanted(e) and not state.history_wanted(archived)
    state.want_archived()
    state.want_archived()
    state.when_archived_wanted(lambda: calls.append("late"))
    assert calls == ["early", "late"]
    assert state.history_wanted(archived)
