"""bench.compare end to end on a tiny configuration, and its statistics against closed forms."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bench.compare import stats
from bench.compare.cli import main
from tests.servers import ThreadServer

TINY = ["--runs", "2", "--tasks", "cartpole", "--methods", "ephe-ab-mean", "ephe-iw-ab-mean"]
TINY += ["--budget", "60", "--jobs", "1"]


def test_kaplan_meier_median_with_censored_runs() -> None:
    first = np.array([20, 40, 60, 81, 81])
    censored = np.array([False, False, False, True, True])
    # 3 of 5 runs succeed by 60 episodes: S(60) = 0.4 ≤ ½, S(40) = 0.6
    assert stats.km_median(first, censored) == 60.0
    np.testing.assert_allclose(
        stats.km_curve(first, censored, np.array([0, 40, 80.0])), [1, 0.6, 0.4]
    )
    # more than half censored: no median within the budget
    assert stats.km_median(first, np.array([False, True, True, True, True])) is None
    lo, hi = stats.median_ci(first, censored)
    assert lo is not None and lo <= 60 and (hi is None or hi >= 60)


def test_tiny_comparison_writes_every_file_in_process_and_over_http(
    tmp_path: Path, live: ThreadServer
) -> None:
    assert main([*TINY, "--out", str(tmp_path / "a")]) == 0
    assert main([*TINY, "--out", str(tmp_path / "b"), "--server", live.url]) == 0
    for name in ("compare.json", "cartpole.csv", "cartpole.png", "README.md"):
        assert (tmp_path / "a" / name).stat().st_size > 0
    a = json.loads((tmp_path / "a" / "compare.json").read_text())
    b = json.loads((tmp_path / "b" / "compare.json").read_text())
    rows = {r["key"]: r for r in a["tasks"]["cartpole"]["methods"]}
    assert set(rows) == {"ephe-ab-mean", "ephe-iw-ab-mean"}
    for key, row in rows.items():
        assert row["runs"] == 2 and row["iterations"] == 3 and row["episodes"] == 120
        assert set(row["success"]) == {"60"}
        assert all(0.0 <= f <= 1.0 for f in row["success"].values())
        assert len(row["sigma_ratio_per_run"]) == 2
        other = next(r for r in b["tasks"]["cartpole"]["methods"] if r["key"] == key)
        # the same experiments through the server: the same episodes and updates
        assert other["mean_return"] == row["mean_return"]
        assert other["sigma_ratio_per_run"] == row["sigma_ratio_per_run"]
    # the paired first runs of both methods see the same first iteration (same seeds, θ)
    assert rows["ephe-ab-mean"]["first_success_episodes"] is not None


@pytest.mark.parametrize("rule", ["mean", "found"])
def test_success_rules_and_budgets(rule: str) -> None:
    from bench.compare.plan import TASKS

    task = TASKS["cartpole" if rule == "mean" else "approach"]
    returns = np.zeros((2, 3, 4))
    returns[0, 1, :] = task.success_return  # run 0: every sample succeeds at iteration 1
    returns[1, 2, 0] = task.success_return  # run 1: one sample at iteration 2
    from bench.reproduce.figures import Line
    from bench.reproduce.lockstep import LineRuns

    runs = LineRuns(
        Line("x", "x", "ephe-ab-mean"),
        np.ones(1),
        returns,
        np.zeros((2, 3), dtype=np.int64),
        np.zeros((2, 3)),
        np.ones((2, 3, 1)),
        np.zeros((2, 1)),
    )
    out = stats.outcomes(task, runs, 1)
    assert out.episodes.tolist() == [4, 8, 12]
    if rule == "mean":
        assert out.success.tolist() == [[False, True, False], [False, False, False]]
        assert out.first.tolist() == [8, 13] and out.censored.tolist() == [False, True]
    else:
        assert out.success.tolist() == [[False, True, True], [False, False, True]]
        assert out.first.tolist() == [8, 12] and not out.censored.any()
    assert stats.success_fraction(out, 9) == 0.5
    assert stats.at_budget(out, 3) is None


def _runs(final_eta: np.ndarray) -> Any:
    from bench.reproduce.figures import Line
    from bench.reproduce.lockstep import LineRuns

    r = final_eta.shape[0]
    return LineRuns(
        Line("x", "x", "ephe-ab-mean"),
        np.ones(final_eta.shape[1]),
        np.zeros((r, 1, 1)),
        np.zeros((r, 1), dtype=np.int64),
        np.zeros((r, 1)),
        np.ones((r, 1, final_eta.shape[1])),
        final_eta,
    )


def test_final_test_runs_each_final_eta_from_every_start() -> None:
    from agent.tasks.approach import HAND_THETA
    from bench.compare.final_test import final_test
    from bench.compare.plan import TASKS

    hand = np.array(HAND_THETA)
    # run 0 ends on the hand-tuned θ (it approaches from every start), run 1 on θ = 0
    result = final_test(TASKS["approach"], _runs(np.stack([hand, np.zeros_like(hand)])))
    assert result["starts_succeeded_per_run"] == [4, 0]
    assert result["runs_every_start"] == 1 and result["runs_mean_succeeds"] == 1
    assert len(result["mean_return_per_start"]) == 4
    assert all(v >= 9000 / 2 for v in result["mean_return_per_start"])  # (hand + 0) / 2


def test_the_default_method_is_the_contracts_and_marked_as_ours() -> None:
    from bench.compare.plan import ABLATION_LINES, ALL_LINES, OURS, TASKS, label_of
    from bench.compare.report import _styles
    from ephe.contract import DEFAULT_METHOD

    assert OURS == DEFAULT_METHOD and OURS in ALL_LINES
    assert label_of(OURS).endswith("(ours)")
    assert not any(label_of(k).endswith("(ours)") for k in ALL_LINES if k != OURS)
    # the collapse study takes EPHE-IW-AB-mean apart whatever the default is
    assert {line.method for line in ABLATION_LINES} == {"ephe-iw-ab-mean"}
    # the gradient methods at their best beside the paper's, on every simulated benchmark
    for key in ("pendulum", "cartpole", "balancer"):
        methods = TASKS[key].default_methods or ()
        assert {"pgpe", "nes", "sys-pgpe", "snes", OURS} <= set(methods)
    styles = _styles(list(TASKS["cartpole"].default_methods or ()))
    colors = [s["color"] for k, s in styles.items()]
    assert len(set(colors)) == len(colors)  # no two lines of a figure share a colour


def test_multistart_effect_compares_the_final_eta_under_both_protocols() -> None:
    from bench.compare import multistart_effect

    def row(per_run: list[float], found: int) -> dict[str, Any]:
        test = {
            "mean_return": float(np.mean(per_run)),
            "mean_return_per_run": per_run,
            "runs_every_start": sum(v >= 9000 for v in per_run),
            "runs_mean_succeeds": sum(v >= 9000 for v in per_run),
        }
        hardware = {"successful_runs": found}
        return {"key": "m", "label": "M", "runs": 6, "episodes": 600, "hardware": hardware,
                "final_test": test}  # fmt: skip

    low, high = [1000.0, 2000, 1500, 1200, 1800, 1700], [9500.0, 9100, 9900, 9700, 9300, 9600]
    tasks = {
        "approach": {"methods": [row(low, 4)]},
        "approach-x4": {"methods": [row(high, 2)]},
    }
    (effect,) = multistart_effect.effect(tasks)
    assert effect["one_start"]["episodes"] == effect["four_starts"]["episodes"] == 100
    assert effect["four_starts"]["final_eta_every_start"] == 6
    assert effect["final_eta_four_vs_one"]["outcome"] == "greater"
    assert any("X1–X4 per θ" in line for line in multistart_effect.lines([effect]))
    # one protocol alone: nothing to compare
    assert multistart_effect.effect({"approach": tasks["approach"]}) == []


def test_never_worse_is_not_met_by_comparing_nothing() -> None:
    from bench.compare import goals

    def block(keys: list[str], worse: list[dict[str, Any]]) -> dict[str, Any]:
        rows = [{"key": k, "success": {}, "mean_return": {}} for k in keys]
        return {"methods": rows, "ours_significantly_worse": worse}

    never = goals.check({"tasks": {}}, "ours")[-1]
    assert never["measured"] is None and not never["met"]
    # ours alone on a task is no comparison either
    alone = goals.check({"tasks": {"pendulum": block(["ours"], [])}}, "ours")[-1]
    assert alone["measured"] is None and not alone["met"]
    some = goals.check({"tasks": {"pendulum": block(["ours", "x"], [])}}, "ours")[-1]
    assert some["partly_measured"] and not some["met"] and some["cases"] == 0
    every = {k: block(["ours", "x"], []) for k in goals.GOAL_TASKS}
    assert goals.check({"tasks": every}, "ours")[-1]["met"]
    every["approach"] = block(["ours", "x"], [{"budget": 100}])
    assert not goals.check({"tasks": every}, "ours")[-1]["met"]
