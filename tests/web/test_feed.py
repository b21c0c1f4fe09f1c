"""The dashboard's link to a real server over loopback: catching up from the history,
following the live events, and coming back after the server restarts."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest

from ephe.client import Backoff, LearnerClient
from tests import loopback
from tests.servers import ProcessServer, ThreadServer, experiment_body, free_port
from tests.web.handmade import answer_iterations
from web.feed import Feed
from web.model import LabState

FAST = Backoff(first=0.05, cap=0.5)


def wait_for(condition: Callable[[], bool], timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError("the dashboard's state did not get there")
        time.sleep(0.02)


@pytest.fixture
def feed_for() -> Iterator[Callable[[str], tuple[Feed, LabState]]]:
    feeds: list[Feed] = []

    def make(url: str) -> tuple[Feed, LabState]:
        state = LabState()
        feed = Feed(LearnerClient(url), state, backoff=FAST, refresh_every=0.5).start()
        feeds.append(feed)
        return feed, state

    yield make
    for feed in feeds:
        feed.stop()
        feed.api.close()


def test_catches_up_then_follows_the_events(
    live: ThreadServer, client: httpx.Client, feed_for: Callable[[str], tuple[Feed, LabState]]
) -> None:
    e = client.post("/api/experiments", json=experiment_body(max_iterations=6)).json()
    answer_iterations(live.url, e["id"], 2)
    feed, state = feed_for(live.url)
    wait_for(lambda: state.history_length(e["id"]) == 2)
    assert state.connection.state == "live"
    # New iterations arrive by the stream (the list is re-read only every 0.5 s, the history
    # never): the records equal the server's history.
    answer_iterations(live.url, e["id"], 2)
    wait_for(lambda: state.history_length(e["id"]) == 4)
    history = client.get(f"/api/experiments/{e['id']}/history").json()
    held = state.history(e["id"])
    assert [r.mean for r in held] == [h["mean"] for h in history]
    assert [r.returns for r in held] == [tuple(h["returns"]) for h in history]
    held_e = state.experiment(e["id"])
    assert held_e is not None and held_e.iteration == 4 and held_e.eta == tuple(history[-1]["eta"])
    assert feed.catch_ups == 1
    # The methods a new experiment may use are the server's own list, where it has one.
    answer = client.get("/api/methods")
    assert state.methods_listed() == (answer.status_code == 200)
    if answer.status_code == 200:
        assert state.methods() == tuple(m["name"] for m in answer.json())
    else:
        assert answer.status_code == 404 and state.methods() == (e["method"],)
    # A status change and a live pose.
    client.post(f"/api/experiments/{e['id']}/pause").raise_for_status()
    wait_for(lambda: getattr(state.experiment(e["id"]), "status", None) == "paused")
    client.post(
        f"/api/experiments/{e['id']}/telemetry", json={"agent": "bot", "pose": {"phi": 0.25}}
    ).raise_for_status()
    wait_for(lambda: state.telemetry(e["id"]) is not None)
    telemetry = state.telemetry(e["id"])
    assert telemetry is not None and telemetry.pose == {"phi": 0.25} and telemetry.agent == "bot"
    # An experiment created while watching appears with its agents' work.
    second = client.post("/api/experiments", json=experiment_body(name="second")).json()
    wait_for(lambda: state.experiment(second["id"]) is not None)
    answer_iterations(live.url, second["id"], 1, agent="bot-2")
    wait_for(lambda: state.history_length(second["id"]) == 1)
    held_second = state.experiment(second["id"])
    assert held_second is not None and "bot-2" in held_second.agents_at_work(time.time())


def test_a_token_is_sent_and_a_refusal_is_shown(
    tmp_path: Path, feed_for: Callable[[str], tuple[Feed, LabState]]
) -> None:
    from server.settings import Settings

    server = ThreadServer(Settings(db_path=tmp_path / "t.sqlite3", token="s3cret")).start()
    try:
        _, state = feed_for(server.url)
        wait_for(lambda: state.connection.state == "reconnecting")
        assert "401" in state.connection.detail
        state2 = LabState()
        api = LearnerClient(server.url, token="s3cret")
        api.create_experiment(experiment_body())
        feed = Feed(api, state2, backoff=FAST).start()
        try:
            wait_for(lambda: len(state2.experiments()) == 1)
            assert state2.connection.state == "live"
        finally:
            feed.stop()
            api.close()
    finally:
        server.stop()


@pytest.mark.slow
def test_survives_a_server_restart_and_catches_up(
    tmp_path: Path, feed_for: Callable[[str], tuple[Feed, LabState]]
) -> None:
    db = tmp_path / "restart.sqlite3"
    port = free_port()
    server = ProcessServer(db, port).start()
    try:
        e = loopback.post(f"{server.url}/api/experiments", json=experiment_body()).json()
        answer_iterations(server.url, e["id"], 2)
        feed, state = feed_for(server.url)
        wait_for(lambda: state.history_length(e["id"]) == 2)
        server.kill9()
        wait_for(lambda: state.connection.state == "reconnecting")
        server = ProcessServer(db, port).start()
        answer_iterations(server.url, e["id"], 3)
        wait_for(lambda: state.history_length(e["id"]) == 5)
        assert state.connection.state == "live"
        history = loopback.get(f"{server.url}/api/experiments/{e['id']}/history").json()
        assert [r.mean for r in state.history(e["id"])] == [h["mean"] for h in history]
        assert feed.stream.connections >= 2 and feed.catch_ups >= 2
        # And it goes on following the restarted server's events.
        answer_iterations(server.url, e["id"], 1)
        wait_for(lambda: state.history_length(e["id"]) == 6)
        feed.stop()  # before the server: it waits for open event streams to end
    finally:
        server.stop()


@pytest.mark.slow
def test_another_database_behind_the_url_replaces_what_is_held(
    tmp_path: Path, feed_for: Callable[[str], tuple[Feed, LabState]]
) -> None:
    port = free_port()
    server = ProcessServer(tmp_path / "a.sqlite3", port).start()
    try:
        e = loopback.post(f"{server.url}/api/experiments", json=experiment_body()).json()
        answer_iterations(server.url, e["id"], 3)
        feed, state = feed_for(server.url)
        wait_for(lambda: state.history_length(e["id"]) == 3)
        server.kill9()
        server = ProcessServer(tmp_path / "b.sqlite3", port).start()
        other = loopback.post(
            f"{server.url}/api/experiments", json=experiment_body(name="b")
        ).json()
        assert other["id"] == e["id"]
        answer_iterations(server.url, other["id"], 1)
        wait_for(lambda: getattr(state.experiment(e["id"]), "name", None) == "b")
        wait_for(lambda: state.history_length(e["id"]) == 1)
        history = loopback.get(f"{server.url}/api/experiments/{e['id']}/history").json()
        assert state.history(e["id"])[0].mean == history[0]["mean"]
        feed.stop()
    finally:
        server.stop()


@pytest.mark.slow
def test_the_command_serves_the_page_on_loopback_and_stops_on_sigterm(live: ThreadServer) -> None:
    import signal
    import subprocess
    import sys

    from tests.servers import ROOT

    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "web", "--server", live.url, "--port", str(port)],
        cwd=ROOT,
        stderr=subprocess.PIPE,
    )
    try:
        wait_for(lambda: _answers(f"http://127.0.0.1:{port}/"), timeout=60)
        page = loopback.get(f"http://127.0.0.1:{port}/")
        assert page.status_code == 200 and "<html" in page.text.lower()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(20) == 0
        err = proc.stderr.read().decode() if proc.stderr else ""
        assert f"watching {live.url}" in err and f"open http://127.0.0.1:{port}" in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)


def _answers(url: str) -> bool:
    try:
        return loopback.get(url, timeout=1).status_code == 200
    except httpx.TransportError:
        return False
