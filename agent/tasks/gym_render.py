"""The Gymnasium envs' ``rgb_array`` frames, drawn from what the project already draws from.

A side view posed from the model's trajectory row and geometry, the same fields and dimensions
the dashboard poses its 3-D models from (``phi`` 0 = upright, ``x`` the cart, ``vartheta`` the
wheel rotation with the axle at x = r ϑ; ``l``, ``r``, ``h``, ``x_max`` from the geometry).
The approach task's frame is what its phone sees: :func:`agent.vision.render.render` from the
robot's pose, the frame the simulated camera is read from (sensor noise off, so a frame is a
function of the state).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from agent.tasks.base import Array, EpisodeModel

Frame = npt.NDArray[np.uint8]

HEIGHT, WIDTH = 400, 600
SKY, FLOOR, BODY, ROD, WHEEL, MARK = (
    (235, 238, 242),
    (120, 110, 100),
    (60, 90, 160),
    (200, 120, 50),
    (40, 40, 40),
    (200, 60, 60),
)


class Canvas:
    """An RGB image with a world frame: metres right and up from (centre, ground row)."""

    def __init__(self, scale: float, centre_x: float = 0.0, ground: float = 0.75) -> None:
        self.image = np.empty((HEIGHT, WIDTH, 3), dtype=np.uint8)
        self.image[:] = SKY
        self.scale, self.centre_x, self.ground_row = scale, centre_x, ground * HEIGHT
        self.rows = np.arange(HEIGHT, dtype=np.float64)[:, None]
        self.cols = np.arange(WIDTH, dtype=np.float64)[None, :]
        self.image[int(self.ground_row) :] = FLOOR

    def pixel(self, x: float, y: float) -> tuple[float, float]:
        return WIDTH / 2 + (x - self.centre_x) * self.scale, self.ground_row - y * self.scale

    def segment(self, a: Sequence[float], b: Sequence[float], width: float, rgb: Any) -> None:
        """A rod from a to b (world), ``width`` metres thick."""
        (c0, r0), (c1, r1) = self.pixel(*a), self.pixel(*b)
        dc, dr = c1 - c0, r1 - r0
        length2 = max(dc * dc + dr * dr, 1e-12)
        s = np.clip(((self.cols - c0) * dc + (self.rows - r0) * dr) / length2, 0.0, 1.0)
        dist2 = (self.cols - c0 - s * dc) ** 2 + (self.rows - r0 - s * dr) ** 2
        self.image[dist2 <= (0.5 * width * self.scale) ** 2] = rgb

    def disc(self, centre: Sequence[float], radius: float, rgb: Any) -> None:
        c, r = self.pixel(*centre)
        inside = (self.cols - c) ** 2 + (self.rows - r) ** 2 <= (radius * self.scale) ** 2
        self.image[inside] = rgb


def frame(model: EpisodeModel, row: Array) -> Frame:
    """The RGB frame ``(H, W, 3)`` of one trajectory row of ``model``."""
    values = dict(zip(model.trajectory_fields, (float(v) for v in row), strict=True))
    geometry: Mapping[str, Any] = model.geometry
    kind = geometry["kind"]
    if kind == "approach":
        return _camera_frame(model, values)
    if kind == "pendulum":
        return _pendulum(values, geometry)
    if kind == "cartpole":
        return _cartpole(values, geometry)
    if kind == "balancer":
        return _balancer(values, geometry)
    raise ValueError(f"no frame is drawn for models of kind {kind!r}")


def _pendulum(v: Mapping[str, float], g: Mapping[str, Any]) -> Frame:
    length = float(g["l"])
    canvas = Canvas(scale=0.4 * HEIGHT / length, ground=0.5)
    canvas.image[:] = SKY  # no floor: the pivot is in the middle of the frame
    tip = (length * math.sin(v["phi"]), length * math.cos(v["phi"]))
    canvas.segment((0.0, 0.0), tip, 0.04 * length, ROD)
    canvas.disc(tip, 0.08 * length, BODY)
    canvas.disc((0.0, 0.0), 0.03 * length, WHEEL)
    return canvas.image


def _cartpole(v: Mapping[str, float], g: Mapping[str, Any]) -> Frame:
    x_max, pole = float(g["x_max"]), 2.0 * float(g["l"])  # l is the pole's half length
    canvas = Canvas(scale=WIDTH / (2.4 * x_max))
    for edge in (-x_max, x_max):  # the track's ends, where the episode stops
        canvas.segment((edge, 0.0), (edge, 0.3), 0.03, MARK)
    top = (v["x"], 0.15)
    canvas.segment((v["x"] - 0.25, 0.075), (v["x"] + 0.25, 0.075), 0.15, BODY)
    tip = (top[0] + pole * math.sin(v["phi"]), top[1] + pole * math.cos(v["phi"]))
    canvas.segment(top, tip, 0.04, ROD)
    return canvas.image


def _balancer(v: Mapping[str, float], g: Mapping[str, Any]) -> Frame:
    r, height = float(g["r"]), float(g["h"])
    axle_x = r * v["vartheta"]
    canvas = Canvas(scale=0.5 * HEIGHT / height, centre_x=axle_x)
    axle = (axle_x, r)
    top = (axle_x + height * math.sin(v["phi"]), r + height * math.cos(v["phi"]))
    canvas.segment(axle, top, 0.25 * height, BODY)
    canvas.disc(axle, r, WHEEL)
    spoke = (axle_x + r * math.sin(v["vartheta"]), r + r * math.cos(v["vartheta"]))
    canvas.segment(axle, spoke, 0.15 * r, SKY)  # the wheel's turn shows
    return canvas.image


def _camera_frame(model: EpisodeModel, v: Mapping[str, float]) -> Frame:
    from agent.vision.render import RenderParams, render

    bgr = render(
        v["px"],
        v["py"],
        v["psi"],
        v["phi"],
        camera=getattr(model, "camera_params"),  # noqa: B009 - the approach model's camera
        target=getattr(model, "target"),  # noqa: B009
        rng=np.random.default_rng(0),
        width=320,
        look=RenderParams(noise_std=0.0),
    )
    return np.ascontiguousarray(bgr[..., ::-1])
