"""The HTTP contract: what clients send (``*Create``) and what they get back (``*Public``)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    WithJsonSchema,
    model_validator,
)

from server.fields import (
    MAX_EPISODES_PER_THETA,
    MAX_ID,
    MAX_PARAMS,
    MAX_SAMPLES_PER_ITERATION,
    MAX_THETA_VALUES_PER_ITERATION,
    AgentName,
    FiniteFloat,
    FreeJSON,
    Note,
    PositiveFloat,
    Tags,
    Text,
    TrajectoryJSON,
)
from server.strategies.registry import Method

ExperimentStatus = Literal["running", "paused", "finished"]


class Strict(BaseModel):
    """What clients send: no unknown fields, no coercion (``true`` is no number, ``"1_000"``
    no integer)."""

    model_config = ConfigDict(extra="forbid", strict=True)


class BoundsIn(Strict):
    lower: list[FiniteFloat | None] = Field(description="per parameter; null = unbounded")
    upper: list[FiniteFloat | None] = Field(description="per parameter; null = unbounded")
    mode: Literal["resample", "clip"] = Field(
        "resample",
        description="resample: redraw θ rows outside the box (then clip after 100 rounds); "
        "clip: move each value onto the box",
    )


class ExperimentCreate(Strict):
    name: Text = Field(min_length=1, max_length=200)
    task: str = Field(
        pattern=r"^[a-z0-9][a-z0-9_.-]{0,63}$",
        description="the task the agents run, e.g. pendulum, cartpole, balancer, balancer-hw, "
        "approach, or a lab's own",
    )
    method: Method
    param_names: list[Annotated[Text, Field(min_length=1, max_length=64)]] = Field(
        min_length=1, max_length=MAX_PARAMS
    )
    eta0: list[FiniteFloat] = Field(description="initial mean η₀, one per parameter")
    sigma0: list[PositiveFloat] = Field(description="initial SD σ₀ > 0, one per parameter")
    n_per_iteration: int = Field(20, ge=2, le=MAX_SAMPLES_PER_ITERATION, description="N")
    options: FreeJSON = Field(default_factory=dict, description="method options; see /docs")
    max_iterations: int | None = Field(None, ge=1, le=1_000_000)
    seed: int | None = Field(None, ge=0, lt=2**63)
    bounds: BoundsIn | None = None
    lease_seconds: float | None = Field(
        None, gt=0, le=7 * 86400, description="a lease not answered in time goes to another agent"
    )
    episodes_per_theta: int = Field(
        1,
        ge=1,
        le=MAX_EPISODES_PER_THETA,
        description="episodes an agent runs per θ, the j-th from start j mod n_starts of the "
        "task's schedule; it posts their mean, with metrics episode_returns",
    )
    tags: Tags = Field(default_factory=list)
    note: Note = ""

    @model_validator(mode="after")
    def _shapes(self) -> ExperimentCreate:
        dim = len(self.param_names)
        if len(set(self.param_names)) != dim:
            raise ValueError("param_names must be unique")
        if len(self.eta0) != dim or len(self.sigma0) != dim:
            raise ValueError(
                f"eta0 and sigma0 need one value per parameter ({dim} names), got "
                f"{len(self.eta0)} and {len(self.sigma0)}"
            )
        if self.bounds is not None and (
            len(self.bounds.lower) != dim or len(self.bounds.upper) != dim
        ):
            raise ValueError(f"bounds.lower and bounds.upper need {dim} values each")
        if dim * self.n_per_iteration > MAX_THETA_VALUES_PER_ITERATION:
            raise ValueError(
                f"{self.n_per_iteration} samples of {dim} parameters is more than "
                f"{MAX_THETA_VALUES_PER_ITERATION} values per iteration"
            )
        return self


class ProgressPublic(BaseModel):
    answered: int
    leased: int
    free: int


class AgentPublic(BaseModel):
    name: str
    last_seen: float
    answered: int


class ExperimentPublic(BaseModel):
    id: int
    name: str
    task: str
    method: Method
    param_names: list[str]
    eta0: list[float]
    sigma0: list[float]
    eta: list[float] = Field(description="the search distribution's mean now")
    sigma: list[float] = Field(description="the search distribution's SD now")
    n_per_iteration: int
    options: dict[str, Any] = Field(description="the method's options with defaults filled in")
    max_iterations: int | None
    seed: int = Field(description="the seed of the experiment's random stream (drawn if not given)")
    bounds: BoundsIn | None
    lease_seconds: float
    episodes_per_theta: int = Field(description="episodes per θ; the posted return is their mean")
    status: ExperimentStatus
    tags: list[str]
    note: str
    archived_at: float | None = Field(
        description="when it was archived (hidden from the default list, no new leases); "
        "null: it is not"
    )
    iteration: int = Field(description="the iteration being sampled (= updates done)")
    progress: ProgressPublic = Field(description="samples of the current iteration")
    agents: list[AgentPublic] = Field(description="agents seen in the last 10 minutes")
    created_at: float
    updated_at: float


class ExperimentPatch(Strict):
    """``PATCH /api/experiments/{id}``: the labels to change; a field left out is kept."""

    name: Text | None = Field(None, min_length=1, max_length=200)
    tags: Tags | None = Field(None, description="the new list (replaces the old one)")
    note: Note | None = None


class DeletionPublic(BaseModel):
    experiment_id: int
    removed: dict[str, int] = Field(description="rows removed, per table")
    live_leases: dict[str, int] = Field(
        description="with force: the live leases removed, samples per agent"
    )


class LeaseCreate(Strict):
    count: int = Field(1, ge=1, le=MAX_SAMPLES_PER_ITERATION)
    agent: AgentName
    wait: float = Field(
        0.0,
        ge=0,
        le=30,
        description="seconds to hold the request open when no sample is free (long poll)",
    )


StoreId = Annotated[str, Field(min_length=1, max_length=64)]


class SampleLeasePublic(BaseModel):
    id: int
    theta: list[float]
    iteration: int
    index: int = Field(description="the sample's position in its iteration (episode number)")
    lease_expires_at: float
    experiment_id: int = Field(description="the experiment the sample belongs to")
    store_id: str = Field(
        description="the identity of the server's database; post it back with the result so "
        "a result leased from another database is refused"
    )


class LeasePublic(BaseModel):
    experiment_id: int
    iteration: int
    status: ExperimentStatus
    next: Literal["work", "wait", "stop"] = Field(
        description="work: run the samples; wait: ask again after retry_after seconds; "
        "stop: the experiment is finished"
    )
    retry_after: float | None
    store_id: str = Field(description="the identity of the server's database")
    samples: list[SampleLeasePublic]


class LeaseRenewCreate(Strict):
    agent: AgentName


class ResultCreate(Strict):
    model_config = ConfigDict(extra="forbid", strict=True, populate_by_name=True)

    ret: FiniteFloat = Field(alias="return", description="R(h) of the episode")
    agent: AgentName | None = Field(None, description="who ran it (default: the lease holder)")
    trajectory: TrajectoryJSON | None = Field(None, description="decimated episode for replay")
    metrics: FreeJSON = Field(default_factory=dict)
    store_id: StoreId | None = Field(
        None, description="the lease's store_id; another store's is refused with 409"
    )
    experiment_id: int | None = Field(
        None, ge=1, le=MAX_ID, description="the lease's experiment_id; another is refused with 409"
    )


class ResultPublic(BaseModel):
    model_config = ConfigDict(populate_by_name=True, serialize_by_alias=True)

    sample_id: int
    experiment_id: int
    iteration: int
    ret: float = Field(alias="return")
    accepted: bool = True
    completed_iteration: bool = Field(description="this result completed its iteration")


class ResultItemCreate(ResultCreate):
    sample_id: int = Field(ge=1, le=MAX_ID)


class ResultBatchCreate(Strict):
    """Each item is validated on its own (``ResultItemCreate``): a malformed one is answered
    422 in its place and does not undo the others."""

    results: list[
        Annotated[dict[str, Any], WithJsonSchema({"$ref": "#/components/schemas/ResultItemCreate"})]
    ] = Field(min_length=1, max_length=MAX_SAMPLES_PER_ITERATION)


class ResultItemPublic(BaseModel):
    model_config = ConfigDict(populate_by_name=True, serialize_by_alias=True)

    sample_id: int | None = Field(description="null when the item carried no valid sample_id")
    status: int = Field(
        description="what POST /api/samples/{id}/result would answer: 200, 404, 409, 413, 422"
    )
    accepted: bool
    detail: str | None = Field(None, description="why a result was refused")
    experiment_id: int | None = None
    iteration: int | None = None
    ret: float | None = Field(None, alias="return")
    completed_iteration: bool | None = None


class ResultBatchPublic(BaseModel):
    results: list[ResultItemPublic] = Field(description="one per posted result, in order")


class HistoryEntry(BaseModel):
    iteration: int
    returns: list[float]
    mean: float
    sd: float = Field(description="sample SD (ddof = 1) of the returns")
    se: float = Field(description="SD / √N")
    discarded: int = Field(description="samples that got weight 0 in the update")
    baseline: float | None
    eta: list[float] = Field(description="η after the update")
    sigma: list[float] = Field(description="σ after the update")
    weights: list[float]
    note: str | None
    finished_at: float


class SamplePublic(BaseModel):
    model_config = ConfigDict(populate_by_name=True, serialize_by_alias=True)

    id: int
    experiment_id: int
    iteration: int
    index: int
    theta: list[float]
    status: Literal["free", "leased", "answered"]
    lease_agent: str | None
    lease_expires_at: float | None
    lease_count: int
    ret: float | None = Field(alias="return")
    agent: str | None
    answered_at: float | None
    has_trajectory: bool


class SampleDetailPublic(SamplePublic):
    metrics: dict[str, Any] | None
    trajectory: dict[str, Any] | None


class SampleListPublic(BaseModel):
    experiment_id: int
    iteration: int
    samples: list[SamplePublic]
    next_after: int | None = Field(
        None, description="pass as ``after`` for the next page; null on the last page"
    )


class RejectedPublic(BaseModel):
    model_config = ConfigDict(populate_by_name=True, serialize_by_alias=True)

    id: int
    sample_id: int
    iteration: int
    agent: str | None
    ret: float = Field(alias="return")
    reason: str
    received_at: float


class TelemetryCreate(Strict):
    agent: AgentName
    pose: FreeJSON = Field(description="e.g. {'phi': rad, 'vartheta': rad, 'px', 'py', 'psi'}")
    t: FiniteFloat | None = Field(None, description="the agent's clock, seconds")


class ErrorPublic(BaseModel):
    detail: Any = Field(description="what is wrong, in words (a list of field errors for 422)")


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` for the error statuses a route can answer."""
    text = {
        401: "a token is configured and the request has no valid Bearer token",
        404: "no such experiment or sample",
        409: "conflicts with what is on record (the reason is kept on record too)",
        413: "the body or the trajectory is over the stated limit",
        422: "the request is malformed or unusable for the experiment's method",
    }
    return {c: {"model": ErrorPublic, "description": text[c]} for c in codes}


class InfoPublic(BaseModel):
    store_id: str = Field(description="the identity of this server's database, made with it")
    version: str = Field(description="the ephe-lab version of the server")
    schema_version: int


class Health(BaseModel):
    status: Literal["ok"]
    schema_version: int
