"""The dashboard's small pure parts: the event-stream parser, records, the replay clock,
episodes, the HTML it shows, the CLI, and that web/ imports neither server/ nor agent/."""

from __future__ import annotations

import ast
import math
import random
from pathlib import Path

import numpy as np
import pytest

from ephe.client import Backoff, parse_sse
from ephe.client.pages import ExperimentPage
from ephe.contract import ServerEvent
from tests.web.handmade import approaching, standing_up
from tests.web.test_curves import experiment
from web import html
from web.access import is_loopback
from web.cli import build_parser
from web.episode import model_for, parse_episode, telemetry_episode
from web.model import Connection
from web.palette import MAX_CURVES, assign_slots, rgba
from web.records import parse_experiment, parse_iteration, parse_telemetry
from web.replay import ReplayClock

WEB = Path(__file__).resolve().parents[2] / "web"


def test_web_imports_neither_server_nor_agent() -> None:
    offenders = []
    for path in sorted(WEB.rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            offenders += [
                f"{path.name}: {n}" for n in names if n.split(".")[0] in ("server", "agent")
            ]
    assert offenders == []
    assert len(list(WEB.rglob("*.py"))) > 10  # the scan saw the package


def _web_imports(path: Path) -> set[str]:
    """The ``web.*`` modules ``path`` imports (type-checking imports included)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("web"):
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("web"))
    return found


def test_web_has_no_import_circle() -> None:
    modules = {
        ".".join(p.relative_to(WEB.parent).with_suffix("").parts).removesuffix(".__init__"): p
        for p in WEB.rglob("*.py")
    }
    graph = {m: _web_imports(p) & set(modules) - {m} for m, p in modules.items()}
    state: dict[str, int] = {}  # 1: on the path, 2: done

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for n in sorted(graph[m]):
            assert state.get(n) != 1, " -> ".join([*path, m, n])
            if n not in state:
                visit(n, [*path, m])
        state[m] = 2

    for m in sorted(modules):
        if m not in state:
            visit(m, [])
    assert "web.view" in graph and "web.panels.controls" in graph


def test_sse_parser_follows_the_event_stream_format() -> None:
    lines = [
        ": ping",
        "",
        "event: update",
        'data: {"experiment_id": 3,',
        'data:  "update": {"iteration": 0}}',
        "id: abc-7",
        "",
        "data: not json",
        "",
        "event: reset\r",
        "data: {}",
        "",
        "event: dangling",
    ]
    events = list(parse_sse(lines))
    assert events == [
        ServerEvent("update", {"experiment_id": 3, "update": {"iteration": 0}}, "abc-7"),
        ServerEvent("message", {"text": "not json"}, None),
        ServerEvent("reset", {}, None),
    ]


def test_backoff_doubles_to_its_cap_with_jitter() -> None:
    b = Backoff(first=0.25, cap=5.0)
    rng = random.Random(1)
    delays = [b.delay(k, rng) for k in range(8)]
    for k, d in enumerate(delays):
        base = min(5.0, 0.25 * 2**k)
        assert 0.75 * base <= d <= base


def test_records_parse_the_server_json() -> None:
    data = {
        "id": 4,
        "name": "n",
        "task": "cartpole",
        "method": "pgpe",
        "status": "paused",
        "iteration": 3,
        "max_iterations": None,
        "n_per_iteration": 20,
        "param_names": ["a"],
        "eta0": [0],
        "sigma0": [5],
        "eta": [1.5],
        "sigma": [4],
        "progress": {"answered": 7, "leased": 2, "free": 11},
        "agents": [{"name": "x", "last_seen": 1010.0, "answered": 3}],
        "options": {"alpha_eta": 1e-4},
        "created_at": 1000.0,
    }
    e = parse_experiment(data, clock_offset=10.0)
    assert (e.id, e.status, e.iteration, e.answered, e.eta) == (4, "paused", 3, 7, (1.5,))
    assert e.agents[0].last_seen == 1000.0  # on the dashboard's clock
    body = e.same_settings_body()
    assert body["sigma0"] == [5.0] and body["options"] == {"alpha_eta": 1e-4}
    assert "seed" not in body and body["max_iterations"] is None
    r = parse_iteration(
        {
            "iteration": 0,
            "returns": [1, 2],
            "mean": 1.5,
            "sd": 0.7,
            "se": 0.5,
            "discarded": 1,
            "baseline": None,
            "eta": [0],
            "sigma": [1],
            "weights": [1, 0],
            "note": None,
            "finished_at": 5.0,
        }
    )
    assert r.baseline is None and r.returns == (1.0, 2.0)
    t = parse_telemetry(
        {"experiment_id": 4, "agent": "bot", "pose": {"phi": 0.1, "ok": True, "s": "x"}, "t": 2},
        received=9.0,
    )
    assert t.pose == {"phi": 0.1} and t.t == 2.0


def test_replay_clock_plays_loops_pauses_and_seeks() -> None:
    c = ReplayClock()
    c.load(4.0, now=0.0)
    c.play(now=0.0)
    assert c.tick(1.5) == pytest.approx(1.5)
    c.speed = 2.0
    assert c.tick(2.5) == pytest.approx(3.5)
    assert c.tick(3.0) == pytest.approx(0.5)  # wrapped at the end
    c.pause(3.0)
    assert c.tick(10.0) == pytest.approx(0.5)
    c.seek(3.9, now=10.0)
    assert c.position == pytest.approx(3.9) and not c.playing
    c.seek(99.0, now=10.0)
    assert c.position == 4.0
    c.play(now=11.0)  # at the end, play starts over
    assert c.position == 0.0


def test_episodes_from_trajectories_and_telemetry() -> None:
    sample = {"iteration": 2, "index": 5, "return": 12.5, "trajectory": standing_up()}
    e = parse_episode(sample, "balancer")
    assert e.model == "balancer" and e.iteration == 2 and e.ret == 12.5
    assert e.length == len(sample["trajectory"]["t"])
    assert e.column("phi")[0] == pytest.approx(-math.radians(60.0))
    assert e.index_at(0.05) == 1 and e.index_at(-1.0) == 0 and e.index_at(1e9) == e.length - 1
    assert np.all(e.column("px") == 0.0) and not e.has("px")
    assert parse_episode({"trajectory": approaching()}).model == "approach"
    assert model_for("lab-own", ("x", "phi")) == "cartpole"
    assert model_for("lab-own", ("q",)) is None
    live = telemetry_episode("balancer-hw", {"phi": 0.2, "vartheta": 1.0}, 3.0)
    assert live.model == "balancer" and live.column("phi")[0] == 0.2


def test_slots_keep_their_colour_and_fill_the_lowest_free_one() -> None:
    slots = assign_slots({}, ["a", "b", "c"])
    assert slots == {"a": 0, "b": 1, "c": 2}
    slots = assign_slots(slots, ["c", "d"])
    assert slots == {"c": 2, "d": 0}
    many = assign_slots({}, [str(k) for k in range(MAX_CURVES + 3)])
    assert sorted(many.values()) == list(range(MAX_CURVES))
    assert rgba("#4e79a7", 0.5) == "rgba(78, 121, 167, 0.5)"


def test_header_always_names_the_server() -> None:
    live = html.header("http://lab:8000", True, Connection("live", "", 0.0), 1.0)
    assert "http://lab:8000" in live and "with token" in live and "live" in live
    down = html.header(
        "http://lab:8000", False, Connection("reconnecting", "cannot connect", 10.0, 4.0), 11.0
    )
    assert "http://lab:8000" in down and "token" not in down
    assert "cannot connect" in down and "retrying in 3 s" in down


def test_experiments_table_shows_task_method_status_iteration_and_agents() -> None:
    from web.records import AgentSeen

    e1 = experiment(1, status="finished", iteration=100)
    e2 = experiment(2, method="pgpe", iteration=7, answered=5, agents=(AgentSeen("bot", 95.0, 3),))
    table = html.experiments_table([e1, e2], {2: "#e15759"}, focus=2, now=100.0)
    assert table.index('data-experiment="2"') < table.index('data-experiment="1"')
    for text in (
        "cartpole",
        "ephe-ab-mean",
        "pgpe",
        "finished",
        "running",
        "100/100",
        "7/100",
        "5/4",
        "#e15759",
    ):
        assert text in table
    assert 'title="bot">1<' in table
    assert "No experiments" in html.experiments_table([], {}, None, 0.0)


def test_parameters_table_bars_sigma_over_sigma0() -> None:
    e = experiment(1, eta=(0.25, -1.0), sigma=(1.0, 6.0), iteration=3)
    table = html.parameters_table(e, "b")
    assert "width:50.0%" in table  # σ/σ₀ = 1/2 for a
    assert "width:100.0%" in table and "#e8590c" in table  # σ above σ₀ for b, shown as such
    assert '<tr style="font-weight:700;" data-param="b">' in table  # the chosen one
    assert '<tr style="" data-param="a">' in table and "after 3 updates" in table


def test_readout_names_the_instant() -> None:
    e = parse_episode({"iteration": 1, "index": 0, "trajectory": standing_up()}, "balancer")
    text = html.readout(e, 0)
    assert "iteration 1" in text and "φ = -60 °" in text and "bumper on the floor" in text
    assert "live" in html.readout(e, 0, live="bot")


def test_cli_defaults_bind_loopback_and_take_the_token_from_the_environment(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("EPHE_TOKEN", "s3cret")
    args = build_parser().parse_args(["--server", "http://10.0.0.2:8000"])
    assert (args.host, args.port, args.token) == ("127.0.0.1", 8080, "s3cret")
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("lab.example.org")


class _FakeApi:
    """The REST routes as a feed calls them, from fixed answers."""

    base_url = "http://lab"
    token = None
    clock_offset = 0.0

    def __init__(self, listing: list[dict[str, object]], history: list[dict[str, object]]):
        self.listing = listing
        self.history_rows = history
        self.history_calls: list[int] = []

    def experiment_page(self, archived: str = "exclude") -> ExperimentPage:
        assert archived == "include"  # the dashboard holds archived ones too
        return ExperimentPage(self.listing, len(self.listing), None)  # type: ignore[arg-type]

    def methods(self) -> list[dict[str, object]]:
        return [{"name": "pgpe"}]

    def history(self, experiment_id: int, since: int = 0) -> list[dict[str, object]]:
        self.history_calls.append(since)
        return [h for h in self.history_rows if int(h["iteration"]) >= since]  # type: ignore[call-overload]


def _experiment_json(iteration: int, created_at: float) -> dict[str, object]:
    return {
        "id": 1, "name": "a", "task": "cartpole", "method": "pgpe", "status": "running",
        "iteration": iteration, "max_iterations": 10, "n_per_iteration": 2,
        "param_names": ["a"], "eta0": [0], "sigma0": [1], "eta": [0], "sigma": [1],
        "progress": {"answered": 0, "leased": 0, "free": 2}, "agents": [],
        "created_at": created_at, "updated_at": 10.0 + iteration,
    }  # fmt: skip


def _history_json(iteration: int) -> dict[str, object]:
    return {
        "iteration": iteration, "returns": [1.0, 2.0], "mean": 1.5, "sd": 0.7, "se": 0.5,
        "discarded": 1, "baseline": 1.5, "eta": [0.1], "sigma": [0.9], "weights": [0, 1],
        "note": None, "finished_at": 11.0 + iteration,
    }  # fmt: skip


def test_a_snapshot_older_than_the_stream_does_not_reset_the_history() -> None:
    from web.feed import Feed
    from web.model import LabState

    state = LabState()
    api = _FakeApi([_experiment_json(2, 1.0)], [_history_json(0), _history_json(1)])
    feed = Feed(api, state)  # type: ignore[arg-type]
    feed.catch_up()
    assert state.history_length(1) == 2 and api.history_calls == [0]
    # The stream delivers iteration 2; then the periodic list, taken just before, arrives.
    state.apply_update(1, parse_iteration(_history_json(2)), "running")
    feed.catch_up()
    assert state.history_length(1) == 3 and api.history_calls == [0]
    # The same id created at another time: another database, read afresh.
    api.listing = [_experiment_json(1, 5.0)]
    api.history_rows = [_history_json(0)]
    feed.catch_up()
    assert state.history_length(1) == 1 and api.history_calls == [0, 0]


def test_the_methods_offered_are_the_servers_list() -> None:
    from ephe.client import ServerError
    from web.feed import Feed
    from web.model import LabState

    state = LabState()
    api = _FakeApi([_experiment_json(0, 1.0)], [])
    api.methods = lambda: [{"name": "fem"}, {"name": "cma-es"}]  # type: ignore[method-assign]
    Feed(api, state).catch_up()  # type: ignore[arg-type]
    assert state.methods() == ("fem", "cma-es") and state.methods_listed()

    def not_listed() -> list[dict[str, object]]:
        raise ServerError(404, "Not Found")

    # A server from before GET /api/methods: the methods its experiments use, said so.
    api.methods = not_listed  # type: ignore[method-assign]
    Feed(api, state).catch_up()  # type: ignore[arg-type]
    assert state.methods() == ("pgpe",) and not state.methods_listed()
