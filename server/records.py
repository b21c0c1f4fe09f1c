"""What the learner takes and answers: plain frozen records, free of HTTP and SQL."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from server.bounds import Bounds
from server.errors import Invalid
from server.store import ExperimentRow, SampleRow, Status
from server.strategies.base import Strategy
from server.strategies.options import MethodOptions


@dataclass(frozen=True)
class ExperimentSpec:
    """A validated request to start an experiment. Its fields are the experiment's columns set
    at creation (:data:`server.store.EXPERIMENT_SPEC_COLUMNS`), by the same names."""

    name: str
    task: str
    method: str
    param_names: Sequence[str]
    eta0: Sequence[float]
    sigma0: Sequence[float]
    n_per_iteration: int = 20
    options: Mapping[str, Any] = field(default_factory=dict)
    max_iterations: int | None = None
    seed: int | None = None
    bounds: Bounds | None = None
    lease_seconds: float | None = None
    episodes_per_theta: int = 1
    tags: Sequence[str] = ()
    note: str = ""

    @classmethod
    def from_fields(cls, values: Mapping[str, Any]) -> ExperimentSpec:
        """From a validated request body, whose fields are the spec's (bounds as JSON)."""
        raw_bounds = values.get("bounds")
        bounds = None if raw_bounds is None else Bounds.from_json(raw_bounds)
        return cls(**{**values, "bounds": bounds})

    def method_options(self, strategy: Strategy[Any]) -> MethodOptions:
        """The method's options, parsed once, defaults filled in; Invalid when the spec cannot
        run."""
        dim = len(self.param_names)
        if len(self.eta0) != dim or len(self.sigma0) != dim:
            raise Invalid(
                f"eta0 and sigma0 need one value per parameter ({dim} names), got "
                f"{len(self.eta0)} and {len(self.sigma0)}"
            )
        try:
            options: MethodOptions = strategy.parse_options(
                dict(self.options), self.n_per_iteration, dim
            )
        except ValueError as e:
            raise Invalid(f"options for {self.method}: {e}") from None
        if self.bounds is not None:
            try:
                self.bounds.check(dim)
            except ValueError as e:
                raise Invalid(str(e)) from None
        return options


@dataclass(frozen=True)
class Progress:
    answered: int
    leased: int
    free: int


@dataclass(frozen=True)
class AgentActivity:
    name: str
    last_seen: float
    answered: int


@dataclass(frozen=True)
class ExperimentView:
    row: ExperimentRow
    eta: tuple[float, ...]
    sigma: tuple[float, ...]
    progress: Progress
    agents: tuple[AgentActivity, ...]


@dataclass(frozen=True)
class Lease:
    experiment_id: int
    iteration: int
    status: Status
    samples: tuple[SampleRow, ...]
    #: "work" (samples handed out), "wait" (ask again after retry_after) or "stop" (finished)
    next: Literal["work", "wait", "stop"]
    retry_after: float | None


@dataclass(frozen=True)
class ResultIn:
    ret: float
    agent: str | None = None
    metrics: Mapping[str, Any] | None = None
    trajectory: Mapping[str, Any] | None = None
    #: the store and the experiment the agent leased the sample from, when it says
    store_id: str | None = None
    experiment_id: int | None = None


@dataclass(frozen=True)
class ResultOutcome:
    sample_id: int
    experiment_id: int
    iteration: int
    ret: float
    completed_iteration: bool


def sample_status(sample: SampleRow, now: float) -> Literal["free", "leased", "answered"]:
    """Where a sample stands at ``now``: answered, out on a live lease, or free."""
    if sample.ret is not None:
        return "answered"
    if sample.lease_expires_at is not None and sample.lease_expires_at > now:
        return "leased"
    return "free"
