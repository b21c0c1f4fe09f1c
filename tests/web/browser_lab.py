"""The browser test's rig: the lab it watches (a server with a token, sim workers, hand-made
balancer episodes), the page's data through viser's test hooks, and waiting on conditions.

The page's plot data is read through ``window.__viserTestpoints.uplots`` (keyed by the plot's
id), the scene's poses through ``window.__viserMutable.nodePoseData``.
"""

from __future__ import annotations

import io
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from typing import Any

import httpx
import numpy as np

from ephe.contract import TASK_DEFAULTS
from tests.servers import ROOT, ThreadServer
from tests.web.handmade import answer_iterations, balancer_body, standing_up
from web.app import Dashboard
from web.view import ClientView

TOKEN = "lab-token"
OPERATOR = "operator-0123456789"
#: the balancer's hand-made agent reports success for returns at least this
SUCCESS = 200.0
ARTIFACTS = ROOT / "test-artifacts"


@dataclass
class Lab:
    server: ThreadServer
    api: httpx.Client
    dashboard: Dashboard
    page: Any
    sim_ids: tuple[int, ...]
    running_id: int
    balancer_id: int

    @property
    def view(self) -> ClientView:
        views = self.dashboard.view_list()
        assert len(views) == 1
        return views[0]

    def plot_data(self, uuid: str) -> list[list[float]]:
        data: list[list[float]] = self.page.evaluate(
            "uuid => { const p = window.__viserTestpoints?.uplots?.[uuid];"
            " return p ? p.chart.data.map(a => Array.from(a)) : null; }",
            uuid,
        )
        return data

    def pose(self, name: str) -> dict[str, list[float]] | None:
        pose: dict[str, list[float]] | None = self.page.evaluate(
            "name => { const p = window.__viserMutable?.nodePoseData?.[name];"
            " return p ? {wxyz: Array.from(p.wxyz ?? []), position: Array.from(p.position ?? [])}"
            " : null; }",
            name,
        )
        return pose

    def wait_pose(self, name: str, wxyz: np.ndarray) -> None:
        def there() -> bool:
            pose = self.pose(name)
            return pose is not None and np.allclose(pose["wxyz"], wxyz, atol=1e-6)

        wait_until(there, what=f"the pose of {name}")

    def history(self, experiment_id: int) -> list[dict[str, Any]]:
        result: list[dict[str, Any]] = self.api.get(
            f"/api/experiments/{experiment_id}/history"
        ).json()
        return result

    def band_at_means(self, uuid: str, slot: int, per_slot: int) -> tuple[list[float], ...]:
        """(lower, upper, line) of a slot's band where its line has a value, as charted."""
        data = self.plot_data(uuid)
        first = 1 + per_slot * slot
        lower, upper, line = data[first], data[first + 1], data[first + 2]
        at = [k for k, v in enumerate(line) if isinstance(v, int | float) and math.isfinite(v)]
        return tuple([float(column[k]) for k in at] for column in (lower, upper, line))

    def choose(self, uuid: str, option: str) -> None:
        """Pick ``option`` in the dropdown with this id, by clicking as a person does."""
        self.page.locator(f'[id="{uuid}"]').click()
        self.page.get_by_role("option", name=option, exact=True).click()

    def screenshot(self, name: str) -> bytes:
        ARTIFACTS.mkdir(exist_ok=True)
        shot: bytes = self.page.screenshot(path=str(ARTIFACTS / name))
        return shot


def launch(pw: Any) -> Any:
    """Debian's Chromium, headless, in a fresh profile, as the browser tests drive it."""
    from bench.dashboard_lag import CHROMIUM, FLAGS

    return pw.chromium.launch_persistent_context(
        tempfile.mkdtemp(prefix="ephe-chromium-"),
        executable_path=CHROMIUM,
        headless=True,
        args=FLAGS,
        viewport={"width": 1600, "height": 1000},
        accept_downloads=True,
    )


def wait_until(condition: Any, timeout: float = 30.0, what: str = "the page") -> Any:
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} did not get there in {timeout} s")
        time.sleep(0.1)


def run_sim(url: str, method: str, iterations: int) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "agent",
            "run",
            "--task",
            "cartpole",
            "--method",
            method,
            "--server",
            url,
            "--token",
            TOKEN,
            "--iterations",
            str(iterations),
            "--seed",
            "11",
            "--quiet",
        ],
        cwd=ROOT,
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
        stderr=subprocess.PIPE,
    )


def finite(values: list[float]) -> list[float]:
    # JSON gives whole numbers as int.
    return [float(v) for v in values if isinstance(v, int | float) and math.isfinite(v)]


def mean_series(lab: Lab, experiment_id: int) -> list[float]:
    """The returns plot's mean series of an experiment (slots of 5: lower, upper, mean, …)."""
    view = lab.view
    slot = view.slots[f"e{experiment_id}"]
    data = lab.plot_data(view.learning.returns_plot.uuid)
    return finite(data[1 + 5 * slot + 2]) if data else []


def pixel_spread(png: bytes, box: dict[str, float] | None = None) -> float:
    from PIL import Image

    image = Image.open(io.BytesIO(png)).convert("L")
    if box is not None:
        left, top = int(box["x"]), int(box["y"])
        image = image.crop((left, top, left + int(box["width"]), top + int(box["height"])))
    return float(np.asarray(image, dtype=np.float64).std())


@dataclass(frozen=True)
class Experiments:
    sim_ids: tuple[int, ...]  # two finished cart-pole runs of sim workers
    running_id: int  # a cart-pole run no agent works on
    balancer_id: int  # three iterations of hand-made episodes, reporting success


def make_experiments(server: ThreadServer, api: httpx.Client) -> Experiments:
    balancer = api.post("/api/experiments", json=balancer_body()).json()
    answer_iterations(
        server.url, balancer["id"], 3, standing_up(), token=TOKEN, success_above=SUCCESS
    )
    # A cart-pole run no agent works on: the test answers its iterations while watching.
    body = TASK_DEFAULTS["cartpole"].experiment_body("ephe-ab-sd", n_per_iteration=5, seed=3)
    running = api.post("/api/experiments", json=body).json()
    sims = [run_sim(server.url, m, 5) for m in ("ephe-ab-mean", "fem")]
    for p in sims:
        _, err = p.communicate(timeout=180)
        assert p.returncode == 0, err.decode()
    sim_ids = tuple(
        e["id"]
        for e in api.get("/api/experiments").json()
        if e["task"] == "cartpole" and e["id"] != running["id"]
    )
    assert len(sim_ids) == 2
    return Experiments(sim_ids, int(running["id"]), int(balancer["id"]))
