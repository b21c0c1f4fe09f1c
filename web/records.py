"""What the dashboard reads from the learner server, parsed from the HTTP contract's JSON.

The server's schemas (``server/schemas.py``: ``ExperimentPublic``, ``HistoryEntry``, the
``telemetry`` event) are the source; these are the fields the dashboard shows, typed, and
frozen so a record can be shared between the stream thread and the browser views.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from ephe.contract import ExperimentBody, experiment_body


@dataclass(frozen=True)
class AgentSeen:
    name: str
    last_seen: float  # seconds, on the dashboard's clock
    answered: int


@dataclass(frozen=True)
class Experiment:
    """One experiment as ``GET /api/experiments`` shows it (the fields the dashboard uses)."""

    id: int
    name: str
    task: str
    method: str
    status: str  # running | paused | finished
    iteration: int  # the iteration being sampled (= updates done)
    max_iterations: int | None
    n_per_iteration: int
    param_names: tuple[str, ...]
    eta0: tuple[float, ...]
    sigma0: tuple[float, ...]
    eta: tuple[float, ...]
    sigma: tuple[float, ...]
    answered: int  # samples of the current iteration answered
    leased: int
    agents: tuple[AgentSeen, ...] = ()
    options: Mapping[str, Any] = field(default_factory=dict)
    bounds: Mapping[str, Any] | None = None
    lease_seconds: float | None = None
    created_at: float = 0.0
    episodes_per_theta: int = 1  # episodes an agent spends on each θ (multi-start)
    tags: tuple[str, ...] = ()
    note: str = ""
    archived: bool = False  # hidden unless a view asks for archived experiments

    @property
    def episodes_per_iteration(self) -> int:
        """Episodes an iteration spends: N θ, each on ``episodes_per_theta`` episodes."""
        return self.n_per_iteration * max(1, self.episodes_per_theta)

    @property
    def label(self) -> str:
        return f"#{self.id} {self.method}"

    def agents_at_work(self, now: float, window: float = 120.0) -> tuple[str, ...]:
        """Agents that answered or leased within ``window`` seconds (a lease's default life)."""
        return tuple(a.name for a in self.agents if now - a.last_seen <= window)

    def same_settings_body(self) -> ExperimentBody:
        """The ``POST /api/experiments`` body of a new run with this one's settings (the
        server draws a new seed)."""
        return experiment_body(
            name=self.name,
            task=self.task,
            method=self.method,
            param_names=self.param_names,
            eta0=self.eta0,
            sigma0=self.sigma0,
            n_per_iteration=self.n_per_iteration,
            options=self.options,
            max_iterations=self.max_iterations,
            bounds=self.bounds,
            lease_seconds=self.lease_seconds,
            episodes_per_theta=self.episodes_per_theta if self.episodes_per_theta > 1 else None,
        )


def _floats(values: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def parse_experiment(data: Mapping[str, Any], clock_offset: float = 0.0) -> Experiment:
    """``ExperimentPublic`` JSON → :class:`Experiment`. ``clock_offset`` is the server's clock
    minus the dashboard's, so agents' ``last_seen`` is kept on the dashboard's clock."""
    progress = data.get("progress") or {}
    return Experiment(
        id=int(data["id"]),
        name=str(data["name"]),
        task=str(data["task"]),
        method=str(data["method"]),
        status=str(data["status"]),
        iteration=int(data["iteration"]),
        max_iterations=None if data.get("max_iterations") is None else int(data["max_iterations"]),
        n_per_iteration=int(data["n_per_iteration"]),
        param_names=tuple(str(n) for n in data["param_names"]),
        eta0=_floats(data["eta0"]),
        sigma0=_floats(data["sigma0"]),
        eta=_floats(data["eta"]),
        sigma=_floats(data["sigma"]),
        answered=int(progress.get("answered", 0)),
        leased=int(progress.get("leased", 0)),
        agents=tuple(
            AgentSeen(str(a["name"]), float(a["last_seen"]) - clock_offset, int(a["answered"]))
            for a in data.get("agents", ())
        ),
        options=dict(data.get("options") or {}),
        bounds=data.get("bounds"),
        lease_seconds=None if data.get("lease_seconds") is None else float(data["lease_seconds"]),
        created_at=float(data.get("created_at", 0.0)) - clock_offset,
        episodes_per_theta=int(data.get("episodes_per_theta") or 1),
        tags=tuple(str(t) for t in data.get("tags") or ()),
        note=str(data.get("note") or ""),
        archived=data.get("archived_at") is not None,
    )


def with_agent(experiment: Experiment, agent: str, now: float, answered: int = 0) -> Experiment:
    """``experiment`` with ``agent`` seen at ``now`` (from a ``lease`` or ``result`` event)."""
    agents = {a.name: a for a in experiment.agents}
    old = agents.get(agent)
    agents[agent] = AgentSeen(agent, now, (old.answered if old else 0) + answered)
    return replace(experiment, agents=tuple(sorted(agents.values(), key=lambda a: a.name)))


@dataclass(frozen=True)
class IterationRecord:
    """One finished iteration (``HistoryEntry``): its N returns and the update they made."""

    iteration: int
    returns: tuple[float, ...]
    mean: float
    sd: float
    se: float
    discarded: int
    baseline: float | None
    eta: tuple[float, ...]  # η after the update
    sigma: tuple[float, ...]  # σ after the update
    finished_at: float  # server clock
    note: str | None = None


def parse_iteration(data: Mapping[str, Any]) -> IterationRecord:
    baseline = data.get("baseline")
    return IterationRecord(
        iteration=int(data["iteration"]),
        returns=_floats(data["returns"]),
        mean=float(data["mean"]),
        sd=float(data["sd"]),
        se=float(data["se"]),
        discarded=int(data["discarded"]),
        baseline=None if baseline is None or not math.isfinite(baseline) else float(baseline),
        eta=_floats(data["eta"]),
        sigma=_floats(data["sigma"]),
        finished_at=float(data["finished_at"]),
        note=data.get("note"),
    )


@dataclass(frozen=True)
class Telemetry:
    """A robot's live pose relayed by the server (``telemetry`` event)."""

    experiment_id: int
    agent: str
    pose: Mapping[str, float]
    t: float | None
    received: float  # dashboard clock


def parse_telemetry(data: Mapping[str, Any], received: float) -> Telemetry:
    pose = data.get("pose") or {}
    numeric = {
        str(k): float(v)
        for k, v in pose.items()
        if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
    }
    t = data.get("t")
    return Telemetry(
        experiment_id=int(data["experiment_id"]),
        agent=str(data.get("agent", "")),
        pose=numeric,
        t=None if t is None else float(t),
        received=received,
    )
