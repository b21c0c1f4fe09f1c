"""The ``POST /api/experiments`` body, built in one place for every client."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ephe.contract.wire import BoundsBody, ExperimentBody


def experiment_body(
    *,
    name: str,
    task: str,
    method: str,
    param_names: Sequence[str],
    eta0: Sequence[float],
    sigma0: Sequence[float],
    n_per_iteration: int,
    options: Mapping[str, Any] | None = None,
    max_iterations: int | None = None,
    seed: int | None = None,
    bounds: Mapping[str, Any] | None = None,
    lease_seconds: float | None = None,
    episodes_per_theta: int | None = None,
    tags: Sequence[str] | None = None,
    note: str | None = None,
) -> ExperimentBody:
    """The JSON body that creates an experiment (``ExperimentCreate`` in the server's schema).

    Optional fields left at None are left out, so the server applies its own defaults (it draws
    a seed, keeps leases for its default time).
    """
    body: ExperimentBody = {
        "name": name,
        "task": task,
        "method": method,
        "param_names": list(param_names),
        "eta0": [float(v) for v in eta0],
        "sigma0": [float(v) for v in sigma0],
        "n_per_iteration": int(n_per_iteration),
        "options": dict(options or {}),
        "max_iterations": max_iterations,
    }
    if seed is not None:
        body["seed"] = int(seed)
    if bounds is not None:
        body["bounds"] = _bounds(bounds)
    if lease_seconds is not None:
        body["lease_seconds"] = float(lease_seconds)
    if episodes_per_theta is not None:
        body["episodes_per_theta"] = int(episodes_per_theta)
    if tags is not None:
        body["tags"] = list(tags)
    if note is not None:
        body["note"] = note
    return body


def _bounds(bounds: Mapping[str, Any]) -> BoundsBody:
    out: BoundsBody = {"lower": list(bounds["lower"]), "upper": list(bounds["upper"])}
    if "mode" in bounds:
        out["mode"] = bounds["mode"]
    return out
