"""The comparison's files: ``compare.json``, ``<task>.csv``, ``<task>.png`` and ``README.md``."""

from __future__ import annotations

import csv
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bench.compare import multistart_effect, stats
from bench.compare.goals import GOAL_BUDGETS
from bench.compare.plan import ALL_LINES, OURS, TASKS, label_of
from bench.compare.run import Done
from bench.reproduce.plots import COLORS, DPI, _pyplot, save_png

PAPER_HARDWARE = {
    "balancer-hw": "the paper: EPHE-AB 5/5, PGPE 3/5",
    "approach": "the paper: EPHE-AB 2/5, PGPE 0/5",
    "approach-x4": "the paper, one start per θ: EPHE-AB 2/5, PGPE 0/5",
}


FINAL_TEST_HEAD = (
    "The controller each run ends with (its final η), tested once from each of four starts "
    "(the approach task: X1–X4), outside the budget: mean return, mean per start, and the runs "
    "whose η succeeds from every start and whose mean over the starts does:"
)


def write_csv(path: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    """One row per (method, budget)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "key",
                "budget_episodes",
                "success_fraction",
                "mean_return",
                "median_episodes",
                "ci95_lo",
                "ci95_hi",
                "never_succeeded",
                "final_return_mean",
                "sigma_ratio_median",
                "wall_seconds",
            ]
        )
        for row in rows:
            for budget, fraction in row["success"].items():
                w.writerow(
                    [
                        row["key"],
                        budget,
                        fraction,
                        row["mean_return"][budget],
                        row["median_episodes_to_success"],
                        *row["median_ci95"],
                        row["never_succeeded"],
                        row["final_return_mean"],
                        row["sigma_ratio_median"],
                        row["wall_seconds"],
                    ]
                )


#: colours for the lines the reproduction's figures do not colour (no two alike, none black)
_EXTRA_COLORS = (
    "#bcbd22", "#393b79", "#ad494a", "#31a354", "#a55194", "#6baed6", "#e7ba52", "#637939",
    "#843c39", "#fd8d3c", "#9c9ede", "#ff7f0e",
)  # fmt: skip


def _styles(keys: Sequence[str]) -> dict[str, dict[str, Any]]:
    """One colour per line (the reproduction's for the paper's methods), the lab's default
    method thick and black; the methods with reuse solid, the others dashed."""
    spare = iter(c for c in _EXTRA_COLORS if c not in COLORS.values())
    styles: dict[str, dict[str, Any]] = {}
    for k in (k for k in keys if k != OURS):
        color = COLORS.get(k) or next(spare, "#555555")
        solid = ALL_LINES[k].method.startswith("ephe-iw") if k in ALL_LINES else False
        styles[k] = {"color": color, "linestyle": "-" if solid else "--", "linewidth": 1.4}
    styles[OURS] = {"color": "black", "linestyle": "-", "linewidth": 2.6}
    return styles


def draw(path: Path, task_key: str, dones: Sequence[Done]) -> None:
    """(A) success fraction, (B) Kaplan–Meier: runs without a success yet, (C) mean return,
    all against episodes; the legend beside them, the goals' budgets dotted."""
    plt = _pyplot()
    task = TASKS[task_key]
    fig, (a, b, c) = plt.subplots(1, 3, figsize=(16, 4.8), dpi=DPI)
    styles = _styles([next(iter(d.run.lines)) for d in dones])
    for done in dones:
        (runs,) = done.run.lines.values()
        out = stats.outcomes(task, runs, done.episodes_per_sample)
        style = styles[runs.line.key]
        a.plot(out.episodes, out.success.mean(axis=0), label=label_of(runs.line.key), **style)
        grid = np.concatenate(([0], out.episodes)).astype(np.float64)
        survival = stats.km_curve(out.first, out.censored, grid)
        # hold the last step for half an iteration, so that a success at the budget shows
        grid = np.append(grid, grid[-1] + 0.5 * out.episodes[0])
        b.step(grid, np.append(survival, survival[-1]), where="post", **style)
        c.plot(out.episodes, out.score.mean(axis=0), **style)
    for axis in (a, b, c):
        for budget in GOAL_BUDGETS.get(task_key, ()):
            axis.axvline(budget, color="0.6", linewidth=0.8, linestyle=":")
        axis.set_xlabel("episodes")
    a.set(ylabel="fraction of runs successful", ylim=(-0.02, 1.02))
    a.set_title(f"{task_key}: success ({'found by' if task.hardware else 'at'} the budget)")
    b.set(ylabel="runs without a success yet", ylim=(-0.02, 1.02))
    b.set_title("episodes to first success (Kaplan–Meier)")
    c.axhline(task.success_return, color="0.6", linewidth=0.8)
    c.set(ylabel="mean return (over runs and the iteration's θ)")
    c.set_title(f"mean return (line: success at {task.success_return:g})")
    fig.legend(fontsize=8, loc="center right", frameon=False)
    fig.tight_layout(rect=(0, 0, 0.81, 1))
    save_png(fig, path)
    plt.close(fig)


def _met(goal: Mapping[str, Any]) -> str:
    if goal["measured"] is None:
        return "not measured"
    if goal.get("partly_measured") and goal.get("cases") == 0:
        return "not measured on every task"
    return "yes" if goal["met"] else "**no**"


def _cell(value: Any) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.2f}" if abs(value) < 10 else f"{value:.0f}"
    return str(value)


def task_table(task_key: str, rows: Sequence[Mapping[str, Any]]) -> list[str]:
    budgets = list(rows[0]["success"]) if rows else []
    head = [
        "method",
        *[f"success @{b}" for b in budgets],
        "median episodes [95% CI]",
        "never",
        "final return",
        "σ/σ₀ (median)",
        "wall s",
        "CPU s",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for row in rows:
        lo, hi = row["median_ci95"]
        median = f"{_cell(row['median_episodes_to_success'])} [{_cell(lo)}, {_cell(hi)}]"
        cells = [
            row["label"],
            *[_cell(row["success"].get(b)) for b in budgets],
            median,
            f"{row['never_succeeded']}/{row['runs']}",
            _cell(row["final_return_mean"]),
            f"{row['sigma_ratio_median']:.3g}",
            _cell(row["wall_seconds"]),
            _cell(row.get("cpu_seconds")),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines + _hardware_lines(task_key, rows)


def _hardware_lines(task_key: str, rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The paper's five-run protocol, and each run's final η tested from every start."""
    hardware = [r for r in rows if "hardware" in r]
    if not hardware:
        return []
    lines = ["", f"Five-run protocol ({PAPER_HARDWARE.get(task_key, '')}):", ""]
    for r in hardware:
        h = r["hardware"]
        lines.append(
            f"* {r['label']}: {h['successful_runs']}/{h['runs']} runs within five "
            f"iterations; runs 1–5: {h['first_five']}/5; P(≥ 4 of 5) = "
            f"{h['p_at_least_4_of_5']:.2f}"
        )
    tested = [r for r in hardware if "final_test" in r]
    if tested:
        lines += ["", FINAL_TEST_HEAD, ""]
        lines += ["| method | mean return | per start | every start | mean over the starts |"]
        lines += ["| --- | --- | --- | --- | --- |"]
        for r in tested:
            t = r["final_test"]
            per_start = ", ".join(f"{v:.0f}" for v in t["mean_return_per_start"])
            lines.append(
                f"| {r['label']} | {t['mean_return']:.0f} | {per_start} | "
                f"{t['runs_every_start']}/{r['runs']} | {t['runs_mean_succeeds']}/{r['runs']} |"
            )
    return lines


def write_all(out_dir: Path, result: Mapping[str, Any], dones: Sequence[Done]) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "compare.json").write_text(json.dumps(result, indent=1, ensure_ascii=False) + "\n")
    md = ["# Episodes to success", "", f"`{result['meta']['command']}`", ""]
    if result["meta"].get("not_run"):
        md += ["Not run (not in the cache): " + ", ".join(result["meta"]["not_run"]) + ".", ""]
    elif "--cached-only" in result["meta"]["command"]:
        md += ["Every cell of the run asked for is in the cache: none is missing.", ""]
    if result.get("goals"):
        md += [f"The goals of the lab's default method, `{result['meta']['ours']}`:", ""]
        md += ["| goal | measured | met |", "| --- | --- | --- |"]
        md += [f"| {g['goal']} | {_cell(g['measured'])} | {_met(g)} |" for g in result["goals"]]
        md.append("")
    for task_key, block in result["tasks"].items():
        rows = block["methods"]
        write_csv(out_dir / f"{task_key}.csv", rows)
        draw(
            out_dir / f"{task_key}.png", task_key, [d for d in dones if d.job.task_key == task_key]
        )
        md += [f"## {task_key}", "", f"Success: {block['success']}", ""]
        md += task_table(task_key, rows)
        worse = block["ours_significantly_worse"]
        ours = result["meta"]["ours"]
        if ours not in {r["key"] for r in rows}:
            md += ["", f"{ours} was not run on this task.", ""]
        else:
            md += _worse_lines(ours, worse)
        md += [f"![{task_key}]({task_key}.png)", ""]
    md += multistart_effect.lines(result.get("multistart_effect", []))
    (out_dir / "README.md").write_text("\n".join(md))


def _worse_lines(ours: str, worse: Sequence[Mapping[str, Any]]) -> list[str]:
    cases = "; ".join(
        f"{w['b']} on {w['on']}"
        + (f" at {w['budget']}" if w["budget"] else "")
        + f" (p = {w['p_mann_whitney']:.3g})"
        for w in worse
    )
    return ["", f"{ours} significantly worse (Mann–Whitney, α = 0.05): {cases or 'never'}", ""]
