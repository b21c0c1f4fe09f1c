"""The goals a lab's default method must meet, checked on the comparison's own numbers."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

#: (task, what, budget, threshold): success fraction at a budget, or the mean return at one
SUCCESS_GOALS = (("cartpole", 300, 0.90), ("balancer", 100, 0.95))
#: the pendulum: at least twice the best mean return at 300 episodes measured before (105)
PENDULUM_GOAL = (300, 2 * 105.0)
#: approach: at least 16 of 20 runs within five iterations, and 4 of 5 in the 5-run protocol
APPROACH_GOAL = (16, 4)
#: the budgets the goals name, per task (marked in the figures)
GOAL_BUDGETS: dict[str, tuple[int, ...]] = {
    **{task: (budget,) for task, budget, _ in SUCCESS_GOALS},
    "pendulum": (PENDULUM_GOAL[0],),
}


def _row(block: Mapping[str, Any], key: str) -> Mapping[str, Any] | None:
    return next((r for r in block["methods"] if r["key"] == key), None)


def _at(values: Mapping[str, Any], budget: int) -> Any:
    """The value at the largest reported budget ≤ ``budget``."""
    fitting = [int(b) for b in values if int(b) <= budget]
    return values[str(max(fitting))] if fitting else None


def check(result: Mapping[str, Any], ours: str) -> list[dict[str, Any]]:
    """One row per goal: what it asks, what was measured, whether it is met."""
    tasks = result["tasks"]
    rows: list[dict[str, Any]] = []
    for task, budget, threshold in SUCCESS_GOALS:
        mine = _row(tasks[task], ours) if task in tasks else None
        value = None if mine is None else _at(mine["success"], budget)
        rows.append(
            {
                "goal": f"{task}: success ≥ {threshold:.2f} by {budget} episodes",
                "measured": value,
                "met": value is not None and value >= threshold,
            }
        )
    mine = _row(tasks["pendulum"], ours) if "pendulum" in tasks else None
    value = None if mine is None else _at(mine["mean_return"], PENDULUM_GOAL[0])
    rows.append(
        {
            "goal": f"pendulum: mean return ≥ {PENDULUM_GOAL[1]:g} at {PENDULUM_GOAL[0]} episodes",
            "measured": value,
            "met": value is not None and value >= PENDULUM_GOAL[1],
        }
    )
    mine = _row(tasks["approach"], ours) if "approach" in tasks else None
    hw = None if mine is None else mine.get("hardware")
    rows.append(
        {
            "goal": f"approach: ≥ {APPROACH_GOAL[0]}/20 runs within five iterations, "
            f"≥ {APPROACH_GOAL[1]}/5 in the five-run protocol",
            "measured": None
            if hw is None
            else f"{hw['successful_runs']}/{hw['runs']}; runs 1–5: {hw['first_five']}/5",
            "met": hw is not None
            and hw["successful_runs"] >= APPROACH_GOAL[0]
            and hw["first_five"] >= APPROACH_GOAL[1],
        }
    )
    rows.append(_never_worse(tasks, ours))
    return rows


#: the tasks the "never significantly worse" goal covers
GOAL_TASKS = ("pendulum", "cartpole", "balancer", "balancer-hw", "approach")


def _never_worse(tasks: Mapping[str, Any], ours: str) -> dict[str, Any]:
    """Met only when ours ran on every goal task beside others and was never worse; with no
    task compared it is not measured (no comparison is not a win)."""
    compared = [k for k in GOAL_TASKS if k in tasks and _row(tasks[k], ours) is not None]
    compared = [k for k in compared if len(tasks[k]["methods"]) > 1]
    missing = [k for k in GOAL_TASKS if k not in compared]
    worse = [w for k in compared for w in tasks[k]["ours_significantly_worse"]]
    measured = None
    if compared:
        cases = "1 case" if len(worse) == 1 else f"{len(worse)} cases"
        measured = f"{cases} (compared on: {', '.join(compared)}"
        measured += f"; not compared on: {', '.join(missing)})" if missing else ")"
    return {
        "goal": "never significantly worse than any other method at any budget on any task",
        "measured": measured,
        "met": bool(compared) and not worse and not missing,
        "partly_measured": bool(compared) and bool(missing),
        "cases": len(worse),
    }
