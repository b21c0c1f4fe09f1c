"""bench.task_speed: what it measures and how it compares, not how fast this machine is."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench.task_speed import Measurement, cartpole_goals, main


def row(subject: str, kind: str, batch: int, rate: float) -> Measurement:
    return Measurement(subject, kind, batch, rate, batch / rate)


def test_cartpole_goals_compare_like_with_like() -> None:
    gym = "gymnasium CartPole-v1"
    rows = [
        row("cartpole", "model.step", 400, 12e6),
        row("cartpole", "rollout", 400, 6e6),
        row(gym, "vector env", 400, 8e6),
        row(gym, "vector + policy", 400, 5e6),
        row(gym, "single env loop", 1, 150e3),
        row(gym, "single + policy", 1, 250e3),
    ]
    goals = cartpole_goals(rows, 400)
    step, full = goals["model.step"], goals["rollout"]
    assert step["vs_gymnasium_vector"] == pytest.approx(1.5)
    assert step["vs_gymnasium_single_loop"] == pytest.approx(80.0)
    assert step["matches_vector"] and step["at_least_30x_single"]
    # the rollout (policy included) against Gymnasium's step with the policy in the loop
    assert full["vs_gymnasium_vector"] == pytest.approx(1.2)
    assert full["vs_gymnasium_single_loop"] == pytest.approx(24.0)
    assert full["matches_vector"] and not full["at_least_30x_single"]


def test_the_json_has_every_subject_at_every_batch(tmp_path: Path) -> None:
    out = tmp_path / "speed.json"
    argv = ["--tasks", "cartpole", "--batches", "1", "3", "--seconds", "0.001"]
    assert main([*argv, "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    got = {(r["subject"], r["kind"], r["batch"]) for r in data["rows"]}
    gym = "gymnasium CartPole-v1"
    assert got == {
        *(("cartpole", k, b) for k in ("model.step", "rollout") for b in (1, 3)),
        (gym, "single env loop", 1),
        (gym, "single + policy", 1),
        (gym, "vector env", 3),
        (gym, "vector + policy", 3),
        ("cartpole", "gym vector env", 3),
    }
    for r in data["rows"]:
        assert r["env_steps_per_second"] == pytest.approx(r["batch"] / r["seconds_per_step"])
    assert data["cartpole_goals"]["batch"] == 3
