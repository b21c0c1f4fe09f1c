"""What multi-start evaluation buys, counted in episodes: ``approach`` against ``approach-x4``.

Both protocols spend 100 episodes per run (five updates of 20 episodes): one start per θ on
the paper's schedule (20 θ per update), or each θ from all four starts X1–X4 with the mean
posted (5 θ per update). The paper's criterion (a θ found within five iterations) is not the
same test in both (one episode from the scheduled start against the mean over four), so the
effect is read on equal terms from each run's final η, tested from every start
(`bench/compare/final_test.py`), per method run under both protocols; a Mann–Whitney test
over runs on the final η's mean return over the four starts.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from bench.reproduce.significance import compare

PAIR = ("approach", "approach-x4")


def effect(tasks: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Per method with a final test under both protocols: both tests and their comparison."""
    if not all(key in tasks for key in PAIR):
        return []
    one, four = ({r["key"]: r for r in tasks[key]["methods"]} for key in PAIR)
    rows = []
    for key in one:
        if key not in four or "final_test" not in one[key] or "final_test" not in four[key]:
            continue
        a, b = one[key]["final_test"], four[key]["final_test"]
        c = compare(
            "four starts per θ",
            np.asarray(b["mean_return_per_run"]),
            "one start per θ",
            np.asarray(a["mean_return_per_run"]),
        )
        rows.append(
            {
                "key": key,
                "label": one[key]["label"],
                "one_start": _brief(one[key]),
                "four_starts": _brief(four[key]),
                "final_eta_four_vs_one": c.to_json(),
            }
        )
    return rows


def _brief(row: Mapping[str, Any]) -> dict[str, Any]:
    t = row["final_test"]
    return {
        "episodes": row["episodes"] // row["runs"],
        "found_within_five_iterations": row["hardware"]["successful_runs"],
        "runs": row["runs"],
        "final_eta_mean_return": t["mean_return"],
        "final_eta_every_start": t["runs_every_start"],
        "final_eta_mean_succeeds": t["runs_mean_succeeds"],
    }


def lines(rows: list[dict[str, Any]]) -> list[str]:
    """The README's section (nothing when no method ran under both protocols)."""
    if not rows:
        return []
    why = (__doc__ or "").split("\n\n")[1].replace("\n", " ")
    md = ["## What multi-start buys (approach, 100 episodes per run)", "", why, ""]
    md += [
        "| method | protocol | found within 5 iterations | final η: mean return over X1–X4 "
        "| final η succeeds from every start | final η's mean succeeds |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        for name, b in (("one start per θ", r["one_start"]), ("X1–X4 per θ", r["four_starts"])):
            md.append(
                f"| {r['label']} | {name} | {b['found_within_five_iterations']}/{b['runs']} | "
                f"{b['final_eta_mean_return']:.0f} | {b['final_eta_every_start']}/{b['runs']} | "
                f"{b['final_eta_mean_succeeds']}/{b['runs']} |"
            )
    md.append("")
    for r in rows:
        c = r["final_eta_four_vs_one"]
        md.append(
            f"* {r['label']}: final η's mean return, four starts per θ {c['mean_a']:.0f} against "
            f"one start {c['mean_b']:.0f} (Mann–Whitney p = {c['p_mann_whitney']:.3g}): "
            f"{c['outcome']}"
        )
    return [*md, ""]
