"""The dashboard in headless Chromium, used as a person would: one browser session over a real
server (with a token), sim workers and hand-made balancer episodes, all on loopback
(``tests/web/browser_lab.py``); screenshots go to ``test-artifacts/``.
"""

from __future__ import annotations

import json
import math
import os
import threading
from collections.abc import Iterator
from dataclasses import astuple
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from bench.dashboard_lag import CHROMIUM
from ephe.contract import TASK_DEFAULTS
from server.settings import Settings
from tests.servers import ThreadServer
from tests.web.browser_lab import (
    OPERATOR,
    SUCCESS,
    TOKEN,
    Lab,
    finite,
    launch,
    make_experiments,
    mean_series,
    pixel_spread,
    wait_until,
)
from tests.web.handmade import answer_iterations
from web.app import Dashboard
from web.poses import quat_about

pytestmark = [
    pytest.mark.browser,
    pytest.mark.slow,
    pytest.mark.xdist_group("browser"),
    # scripts/test installs Chromium and sets EPHE_REQUIRE_BROWSER, so there it cannot skip
    pytest.mark.skipif(
        not Path(CHROMIUM).exists() and not os.environ.get("EPHE_REQUIRE_BROWSER"),
        reason="needs Debian's chromium (scripts/test installs it)",
    ),
]


@pytest.fixture(scope="module")
def lab(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Lab]:
    from playwright.sync_api import sync_playwright

    db = tmp_path_factory.mktemp("lab") / "lab.sqlite3"
    server = ThreadServer(Settings(db_path=db, token=TOKEN)).start()
    api = httpx.Client(
        base_url=server.url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=10
    )
    made = make_experiments(server, api)
    trace = tmp_path_factory.mktemp("trace") / "trace.json"
    dashboard = Dashboard(
        server.url, token=TOKEN, operator_token=OPERATOR, port=0, trace=trace
    ).start()
    try:
        with sync_playwright() as pw:
            context = launch(pw)
            try:
                page = context.new_page()
                # The page draws its scene in software: on a busy machine it answers late.
                page.set_default_timeout(120_000)
                page.goto(dashboard.url)
                lab = Lab(server, api, dashboard, page, *astuple(made))
                opened(lab)
                yield lab
            finally:
                context.close()
    finally:
        dashboard.stop()
        api.close()
        server.stop()
    # The trace (bench.dashboard_lag's) says when each plotted iteration arrived and was pushed.
    traced = json.loads(trace.read_text())
    pushed = {(e, i) for _, e, i, _ in traced["pushed"]}
    assert {(made.sim_ids[0], i) for i in range(5)} <= pushed
    received = {(e, i): t for e, i, t in traced["received"]}
    assert all(received[(e, i)] <= t for _, e, i, t in traced["pushed"] if (e, i) in received)


def opened(lab: Lab) -> None:
    """The page is up: one view, its returns plot charted, the software-rendering note shut."""
    wait_until(lambda: len(lab.dashboard.view_list()) == 1, what="the view")
    lab.page.wait_for_function(
        "uuid => window.__viserTestpoints?.uplots?.[uuid]",
        arg=lab.view.learning.returns_plot.uuid,
        timeout=60_000,
    )
    # Headless Chromium renders in software and says so; a person would close it.
    lab.page.evaluate("() => document.querySelector('#webgl-software-rendering button')?.click()")


def test_the_page_shows_the_experiments_and_the_servers_numbers(lab: Lab) -> None:
    page = lab.page
    # The newest task's runs are compared by default: the two sim runs and the idle one.
    view = lab.view
    wait_until(lambda: set(view.selected) == {*lab.sim_ids, lab.running_id}, what="selection")
    for experiment_id in lab.sim_ids:
        means = [h["mean"] for h in lab.history(experiment_id)]
        assert len(means) == 5
        got = wait_until(
            lambda e=experiment_id: mean_series(lab, e),  # type: ignore[misc]
            what="the returns plot",
        )
        np.testing.assert_allclose(got, means, rtol=1e-12)
    # Every return is a dot: the slot's returns series holds all of them.
    first = lab.sim_ids[0]
    data = lab.plot_data(view.learning.returns_plot.uuid)
    dots = finite(data[1 + 5 * view.slots[f"e{first}"] + 4])
    returns = [r for h in lab.history(first) for r in h["returns"]]
    np.testing.assert_allclose(sorted(dots), sorted(returns))
    discarded = lab.plot_data(view.learning.discarded_plot.uuid)
    assert finite(discarded[1 + view.slots[f"e{first}"]]) == [
        float(h["discarded"]) for h in lab.history(first)
    ]
    # The table names every experiment with its task, method, status and iteration.
    table = page.locator('[data-testid="experiments"]')
    for experiment_id in lab.sim_ids:
        row = table.locator(f'tr[data-experiment="{experiment_id}"]')
        text = row.inner_text()
        assert "cartpole" in text and "finished" in text and "5/5" in text
    assert "balancer" in table.inner_text() and "ephe-ab-sd" in table.inner_text()
    # The header says which server it watches, and that the link is live.
    assert page.locator('[data-testid="server-url"]').inner_text() == lab.server.url
    assert "live" in page.locator('[data-testid="connection"]').inner_text()
    # The scene shows the cart-pole of the focused run: its nodes are in the page.
    nodes = page.evaluate("() => Object.keys(window.__viserSceneTree.getState())")
    assert "/lab/cart/pole" in nodes and "/lab/track" in nodes
    png = lab.screenshot("dashboard-cartpole.png")
    assert pixel_spread(png) > 20.0
    canvas = page.locator("canvas").first.bounding_box()
    assert canvas is not None and pixel_spread(png, canvas) > 8.0


def test_the_bands_are_mean_se_and_eta_sigma_in_the_charts_data(lab: Lab) -> None:
    view = lab.view
    first = lab.sim_ids[0]
    # The band around each mean is ± its SE, as the chart holds it.
    for experiment_id in lab.sim_ids:
        lower, upper, mean = lab.band_at_means(
            view.learning.returns_plot.uuid, view.slots[f"e{experiment_id}"], 5
        )
        se = [h["se"] for h in lab.history(experiment_id)]
        np.testing.assert_allclose(mean, [h["mean"] for h in lab.history(experiment_id)])
        np.testing.assert_allclose(lower, np.subtract(mean, se), rtol=1e-12)
        np.testing.assert_allclose(upper, np.add(mean, se), rtol=1e-12)
        assert min(np.subtract(upper, lower)) > 0
    # η ± σ of the parameter shown, from η₀, σ₀ and every update's η, σ.
    shown = wait_until(lambda: view.state.parameter, what="the parameter plot")
    first_run = lab.api.get(f"/api/experiments/{first}").json()
    k = first_run["param_names"].index(shown)
    eta = [first_run["eta0"][k]] + [h["eta"][k] for h in lab.history(first)]
    sigma = [first_run["sigma0"][k]] + [h["sigma"][k] for h in lab.history(first)]
    lower, upper, line = wait_until(
        lambda: (
            (b := lab.band_at_means(view.learning.parameter_plot.uuid, view.slots[f"e{first}"], 3))
            and len(b[2]) == len(eta)
            and b
        ),
        what="the parameter plot",
    )
    np.testing.assert_allclose(line, eta, rtol=1e-12)
    np.testing.assert_allclose(lower, np.subtract(eta, sigma), rtol=1e-12)
    np.testing.assert_allclose(upper, np.add(eta, sigma), rtol=1e-12)


def test_a_finished_iteration_appears_without_reloading(lab: Lab) -> None:
    assert mean_series(lab, lab.running_id) == []
    answer_iterations(lab.server.url, lab.running_id, 1, token=TOKEN)
    expected = [h["mean"] for h in lab.history(lab.running_id)]
    got = wait_until(lambda: mean_series(lab, lab.running_id), timeout=10.0, what="the new point")
    np.testing.assert_allclose(got, expected)
    row = lab.page.locator(f'tr[data-experiment="{lab.running_id}"]')
    wait_until(lambda: "1/100" in row.inner_text(), what="the table's iteration")


def test_what_the_server_token_changes(lab: Lab) -> None:
    # The same page without the server's token: the server refuses it, so it shows nothing.
    bare = Dashboard(lab.server.url, port=0).start()
    page = lab.page.context.new_page()
    try:
        page.goto(bare.url)
        connection = page.locator('[data-testid="connection"]')
        connection.wait_for()
        wait_until(lambda: "401" in connection.inner_text(), what="the refusal")
        assert "No experiments on this server yet" in page.content()
    finally:
        page.close()
        bare.stop()
    # With it the page reads the lab, and the token itself never reaches the browser.
    rows = lab.page.locator("tr[data-experiment]")
    assert rows.count() == len(lab.api.get("/api/experiments").json())
    assert TOKEN not in lab.page.content()


def test_a_browser_without_credentials_cannot_steer(lab: Lab) -> None:
    # The dashboard as the command line made it before it had a door: the server's token and
    # nothing of its own. A page on it may look, not create or pause. (The lab's tab goes
    # there and comes back: one tab drawing in software is what the machine affords.)
    held = Dashboard(lab.server.url, token=TOKEN, port=0).start()
    page = lab.page
    try:
        page.goto(held.url)
        view = wait_until(lambda: held.view_list() and held.view_list()[0], what="the view")
        page.wait_for_function(
            "uuid => window.__viserTestpoints?.uplots?.[uuid]",
            arg=view.learning.returns_plot.uuid,
            timeout=60_000,
        )
        page.evaluate("() => document.querySelector('#webgl-software-rendering button')?.click()")
        page.locator(f'[id="{view.controls.focus_input._impl.uuid}"]').click()
        label = f"#{lab.running_id} cartpole · ephe-ab-sd"
        page.get_by_role("option", name=label, exact=True).click()
        wait_until(lambda: view.focus == lab.running_id, what="the focus")
        before = lab.api.get("/api/experiments").json()
        page.get_by_text("New experiment").click()
        refusals = {
            "Create": "Could not create the experiment",
            "Pause": f"Could not pause #{lab.running_id}",
        }
        for button, title in refusals.items():
            page.get_by_role("button", name=button).click()
            page.get_by_text(title).wait_for()
            # The refusal is shown once the action was refused: nothing has changed.
            assert lab.api.get("/api/experiments").json() == before
    finally:
        page.goto(lab.dashboard.url)
        held.stop()
    opened(lab)


def test_the_operator_token_unlocks_a_browsers_controls(lab: Lab) -> None:
    view, page = lab.view, lab.page
    assert not view.controls.operator
    # (viser's text input carries no id: it is found by its label.)
    token = page.locator(
        'xpath=//label[normalize-space()="Operator token"]/ancestor::div[.//input][1]//input'
    )
    token.fill(OPERATOR)
    token.press("Enter")
    wait_until(lambda: view.controls.token_input.value == OPERATOR, what="the typed token")
    page.get_by_role("button", name="Unlock controls").click()
    operator = page.locator('[data-testid="operator"]')
    wait_until(lambda: "unlocked" in operator.inner_text(), what="the unlocked controls")
    assert view.controls.operator and view.controls.token_input.value == ""


def test_pause_and_resume_from_the_page(lab: Lab) -> None:
    view = lab.view
    label = f"#{lab.running_id} cartpole · ephe-ab-sd"
    lab.choose(view.controls.focus_input._impl.uuid, label)
    wait_until(lambda: view.focus == lab.running_id, what="the focus")
    lab.page.get_by_role("button", name="Pause").click()
    status = lambda: lab.api.get(f"/api/experiments/{lab.running_id}").json()["status"]  # noqa: E731
    wait_until(lambda: status() == "paused", what="the server's status")
    resume = lab.page.get_by_role("button", name="Resume")
    resume.wait_for(state="visible")
    resume.click()
    wait_until(lambda: status() == "running", what="the server's status")


def test_the_balancer_replays_its_episode_and_shows_a_live_pose(lab: Lab) -> None:
    view, page = lab.view, lab.page
    box = view.experiments.checkboxes[lab.balancer_id]
    page.locator(f'[id="{box._impl.uuid}"]').click()
    wait_until(lambda: lab.balancer_id in view.selected, what="the selection")
    check_success_by_episodes(lab)
    lab.choose(view.controls.focus_input._impl.uuid, f"#{lab.balancer_id} balancer · ephe-ab-mean")
    wait_until(
        lambda: view.episodes.episode is not None and view.episodes.episode.task == "balancer",
        what="episode",
    )
    episode = view.episodes.episode
    assert episode is not None and episode.iteration == 2
    # The first instant: lying on the back bumper at φ = −60°, tilted about the axle.
    phi0 = episode.column("phi")[0]
    assert phi0 == pytest.approx(-math.radians(60.0))
    lab.wait_pose("/lab/robot/body", quat_about("y", phi0)[0])
    # Play: the replay moves on through the episode; each frame's pose is the episode's.
    page.get_by_role("button", name="Play").click()
    wait_until(lambda: view.episodes.replay.position > 2.0, what="the replay")
    page.get_by_role("button", name="Pause").click()
    # Paused (under the view's lock, so no frame follows): the page shows frame k, once its
    # last pose has arrived.
    wait_until(lambda: not view.episodes.replay.playing, what="the pause")
    k = view.episodes.shown_index
    vartheta = episode.column("vartheta")[k]
    lab.wait_pose("/lab/robot/wheel_L", quat_about("y", vartheta)[0])
    robot = wait_until(
        lambda: (
            (p := lab.pose("/lab/robot")) and abs(p["position"][0] - 0.03 * vartheta) < 1e-6 and p
        ),
        what="the robot's position",
    )
    assert robot["position"][0] == pytest.approx(0.03 * vartheta, abs=1e-6)
    png = lab.screenshot("dashboard-balancer.png")
    canvas = page.locator("canvas").first.bounding_box()
    assert canvas is not None and pixel_spread(png, canvas) > 8.0
    # A robot's telemetry takes the scene while it is fresh: the robot keeps sending it (at
    # 4 Hz) while the page is looked at, as a bridge does at 30 Hz.
    stop = threading.Event()

    def robot() -> None:
        while True:
            lab.api.post(
                f"/api/experiments/{lab.balancer_id}/telemetry",
                json={"agent": "phone-1", "pose": {"phi": 0.2, "vartheta": 1.0}},
            ).raise_for_status()
            if stop.wait(0.25):
                return

    sender = threading.Thread(target=robot, daemon=True)
    sender.start()
    try:
        lab.wait_pose("/lab/robot/body", quat_about("y", 0.2)[0])
        assert "live" in page.get_by_text("phone-1").inner_text()
    finally:
        stop.set()
        sender.join(10)


def check_success_by_episodes(lab: Lab) -> None:
    """The success plot holds the balancer's closed form: 0 until the iteration whose returns
    first reach SUCCESS, 1 from the episodes spent by its end (N per iteration)."""
    history = lab.history(lab.balancer_id)
    n = len(history[0]["returns"])
    hits = [i for i, h in enumerate(history) if max(h["returns"]) >= SUCCESS]
    x = [0.0] + [float(n * (i + 1)) for i in range(len(history))]
    want = [float(hits != [] and xi >= n * (hits[0] + 1)) for xi in x]
    uuid = lab.view.learning.success_plot.uuid

    def charted() -> list[list[float]] | None:
        data = lab.plot_data(uuid)
        if not data or [float(v) for v in data[0]] != x:
            return None
        return [finite(column) for column in data[1:]]

    columns = wait_until(lambda: (c := charted()) and want in c and c, what="the success plot")
    assert want in columns


def _id(e: dict[str, Any]) -> int:
    return int(e["id"])


def test_create_an_experiment_from_a_tasks_preset(lab: Lab) -> None:
    view, page = lab.view, lab.page
    before = {e["id"] for e in lab.api.get("/api/experiments").json()}
    page.get_by_text("New experiment").click()
    lab.choose(view.controls.task_input._impl.uuid, "pendulum")
    # The methods offered: the server's GET /api/methods, or (a server without that route)
    # those its experiments use; fem is among them either way.
    answer = lab.api.get("/api/methods")
    if answer.status_code == 200:
        offered = tuple(m["name"] for m in answer.json())
    else:
        used = [e["method"] for e in sorted(lab.api.get("/api/experiments").json(), key=_id)]
        offered = tuple(dict.fromkeys(used))
    assert tuple(view.controls.method_input.options) == offered
    lab.choose(view.controls.method_input._impl.uuid, "fem")
    page.get_by_role("button", name="Create").click()
    created = wait_until(
        lambda: [e for e in lab.api.get("/api/experiments").json() if e["id"] not in before],
        what="the new experiment",
    )[0]
    preset = TASK_DEFAULTS["pendulum"]
    assert created["task"] == "pendulum" and created["method"] == "fem"
    assert created["param_names"] == list(preset.param_names)
    assert created["options"]["forgetting"] == 0.05 and created["max_iterations"] == 100
    # The page compares and focuses what it created.
    wait_until(lambda: view.focus == created["id"], what="the focus on the new experiment")
