"""The focused experiment's labels and the download of its export, in headless Chromium: a
viewer sees the labels and downloads the export, only the operator saves labels; archived
experiments are listed when the Experiments panel's toggle asks."""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from bench.dashboard_lag import CHROMIUM
from server.settings import Settings
from tests.servers import ThreadServer, experiment_body
from tests.web.browser_lab import launch, wait_until
from web.app import Dashboard
from web.view import ClientView

pytestmark = [
    pytest.mark.browser,
    pytest.mark.xdist_group("browser"),
    pytest.mark.skipif(
        not Path(CHROMIUM).exists() and not os.environ.get("EPHE_REQUIRE_BROWSER"),
        reason="needs Debian's chromium (scripts/test installs it)",
    ),
]

OPERATOR = "operator-labels-0123456789"


@pytest.fixture
def page_on_lab(tmp_path: Path) -> Iterator[tuple[Any, Dashboard, httpx.Client, int]]:
    from playwright.sync_api import sync_playwright

    server = ThreadServer(Settings(db_path=tmp_path / "lab.sqlite3")).start()
    api = httpx.Client(base_url=server.url, timeout=10)
    body = experiment_body(name="swing-up trial", tags=["arm-a", "v2"], note="seen: it wobbles")
    eid = int(api.post("/api/experiments", json=body).json()["id"])
    samples = api.post(f"/api/experiments/{eid}/samples", json={"count": 4, "agent": "a"})
    for s in samples.json()["samples"]:
        api.post(f"/api/samples/{s['id']}/result", json={"return": 1.0 + s["index"]})
    dashboard = Dashboard(server.url, operator_token=OPERATOR, port=0).start()
    try:
        with sync_playwright() as pw:
            context = launch(pw)
            try:
                page = context.new_page()
                page.set_default_timeout(60_000)
                page.goto(dashboard.url)
                yield page, dashboard, api, eid
            finally:
                context.close()
    finally:
        dashboard.stop()
        api.close()
        server.stop()


def text_input(page: Any, label: str) -> Any:
    # viser's text inputs carry no id: found by their label
    return page.locator(
        f'xpath=//label[normalize-space()="{label}"]/ancestor::div[.//input or .//textarea][1]'
        "//*[self::input or self::textarea]"
    )


def test_labels_are_shown_downloaded_and_saved_by_the_operator_only(
    page_on_lab: tuple[Any, Dashboard, httpx.Client, int],
) -> None:
    page, dashboard, api, eid = page_on_lab
    view: ClientView = wait_until(lambda: dashboard.view_list() and dashboard.view_list()[0])
    wait_until(lambda: view.focus == eid, what="the focus")
    page.evaluate("() => document.querySelector('#webgl-software-rendering button')?.click()")
    page.get_by_text("Labels and export").click()
    labels = page.locator('[data-testid="labels"]')
    wait_until(lambda: "swing-up trial" in labels.inner_text(), what="the labels")
    assert "arm-a" in labels.inner_text() and "seen: it wobbles" in labels.inner_text()
    # a viewer downloads the export: the samples as CSV, named by the server's rule
    with page.expect_download() as download:
        page.get_by_role("button", name="Download").click()
    assert download.value.suggested_filename == f"experiment-{eid}-samples.csv"
    rows = list(csv.DictReader(io.StringIO(Path(download.value.path()).read_text())))
    assert len(rows) == 8 and {"theta.a", "theta.b", "return"} <= set(rows[0])
    # a viewer cannot save labels
    text_input(page, "Tags").fill("changed")
    wait_until(lambda: view.labels.tags_input.value == "changed", what="the typed tags")
    page.get_by_role("button", name="Save labels").click()
    page.get_by_text(f"Could not label #{eid}").wait_for()
    assert api.get(f"/api/experiments/{eid}").json()["tags"] == ["arm-a", "v2"]
    # the operator can
    token = text_input(page, "Operator token")
    token.fill(OPERATOR)
    wait_until(lambda: view.controls.token_input.value == OPERATOR, what="the typed token")
    page.get_by_role("button", name="Unlock controls").click()
    wait_until(lambda: view.controls.operator, what="the unlock")
    text_input(page, "Tags").fill("arm-b, final")
    wait_until(lambda: view.labels.tags_input.value == "arm-b, final", what="the typed tags")
    page.get_by_role("button", name="Save labels").click()
    wait_until(
        lambda: api.get(f"/api/experiments/{eid}").json()["tags"] == ["arm-b", "final"],
        what="the saved tags",
    )
    wait_until(lambda: "final" in labels.inner_text(), what="the shown tags")


def test_archived_experiments_are_listed_when_the_toggle_asks(
    page_on_lab: tuple[Any, Dashboard, httpx.Client, int],
) -> None:
    page, dashboard, api, eid = page_on_lab
    view: ClientView = wait_until(lambda: dashboard.view_list() and dashboard.view_list()[0])
    row = page.locator(f'tr[data-experiment="{eid}"]')
    row.wait_for()
    assert api.post(f"/api/experiments/{eid}/archive").status_code == 200
    row.wait_for(state="detached")
    assert eid not in view.experiments.checkboxes and view.focus is None
    page.locator(f'[id="{view.experiments.archived_input._impl.uuid}"]').click()
    wait_until(lambda: view.state.show_archived, what="the toggle")
    row.wait_for()
    assert "archived" in row.inner_text()
    assert eid in view.experiments.checkboxes
