"""The JSON the learner's HTTP API takes and gives, as typed dictionaries.

The server's pydantic schemas (``server/schemas.py``) validate these shapes; clients (the sim
worker, the robot bridge, the dashboard, the benchmarks) read and build them through these
declarations, so a field's name and type is written once on the client side. They are plain
``dict`` at run time: parsing an answer costs nothing beyond ``json.loads``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, NotRequired, TypedDict

ExperimentStatus = Literal["running", "paused", "finished"]
LeaseNext = Literal["work", "wait", "stop"]
SampleStatus = Literal["free", "leased", "answered"]
StatusAction = Literal["pause", "resume", "stop"]


class BoundsBody(TypedDict):
    lower: list[float | None]  # per parameter; None = unbounded
    upper: list[float | None]
    mode: NotRequired[Literal["resample", "clip"]]


class ExperimentBody(TypedDict):
    """``POST /api/experiments`` (``ExperimentCreate``); build it with
    :func:`ephe.contract.experiment_body`."""

    name: str
    task: str
    method: str
    param_names: list[str]
    eta0: list[float]
    sigma0: list[float]
    n_per_iteration: int
    options: dict[str, Any]
    max_iterations: int | None
    seed: NotRequired[int]
    bounds: NotRequired[BoundsBody]
    lease_seconds: NotRequired[float]
    episodes_per_theta: NotRequired[int]
    tags: NotRequired[list[str]]
    note: NotRequired[str]


class Progress(TypedDict):
    answered: int
    leased: int
    free: int


class AgentSeen(TypedDict):
    name: str
    last_seen: float  # server clock, seconds
    answered: int


class Experiment(TypedDict):
    """An experiment as ``GET /api/experiments/{id}`` answers it (``ExperimentPublic``)."""

    id: int
    name: str
    task: str
    method: str
    param_names: list[str]
    eta0: list[float]
    sigma0: list[float]
    eta: list[float]  # the search distribution's mean now
    sigma: list[float]  # its SD now
    n_per_iteration: int
    options: dict[str, Any]  # with the method's defaults filled in
    max_iterations: int | None
    seed: int
    bounds: BoundsBody | None
    lease_seconds: float
    status: ExperimentStatus
    iteration: int  # the iteration being sampled (= updates done)
    progress: Progress
    agents: list[AgentSeen]
    created_at: float
    updated_at: float
    episodes_per_theta: NotRequired[int]
    tags: NotRequired[list[str]]
    note: NotRequired[str]
    archived_at: NotRequired[float | None]  # when it was archived; None: it is not


class Deletion(TypedDict):
    """``DELETE /api/experiments/{id}`` (``DeletionPublic``)."""

    experiment_id: int
    removed: dict[str, int]  # rows removed per table
    live_leases: dict[str, int]  # with force: the live leases removed, samples per agent


class LeasedSample(TypedDict):
    id: int
    theta: list[float]
    iteration: int
    index: int  # the sample's position in its iteration (episode number)
    lease_expires_at: float
    experiment_id: NotRequired[int]
    store_id: NotRequired[str]


class LeaseAnswer(TypedDict):
    """``POST /api/experiments/{id}/samples``: work on ``samples``, wait ``retry_after`` s, or
    stop."""

    experiment_id: int
    iteration: int
    status: ExperimentStatus
    next: LeaseNext
    retry_after: float | None
    samples: list[LeasedSample]


# "return" is a Python keyword, hence the functional form.
ResultBody = TypedDict(
    "ResultBody",
    {
        "return": float,
        "agent": NotRequired[str],
        "trajectory": NotRequired["TrajectoryJSON"],
        "metrics": NotRequired[dict[str, Any]],
        "store_id": NotRequired[str],
        "experiment_id": NotRequired[int],
    },
)
"""``POST /api/samples/{id}/result``: R(h) of the episode, who ran it, what it measured."""


class ResultItem(ResultBody):
    """One result of ``POST /api/results``; judged as if posted alone."""

    sample_id: int


ResultAnswer = TypedDict(
    "ResultAnswer",
    {
        "sample_id": int,
        "experiment_id": int,
        "iteration": int,
        "return": float,
        "accepted": bool,
        "completed_iteration": bool,
    },
)

BatchItemAnswer = TypedDict(
    "BatchItemAnswer",
    {
        "sample_id": int,
        "status": int,  # what the single-result route would answer: 200, 404, 409, 413, 422
        "accepted": bool,
        "detail": str | None,  # why a result was refused
        "experiment_id": int | None,
        "iteration": int | None,
        "return": float | None,
        "completed_iteration": bool | None,
    },
)


class BatchAnswer(TypedDict):
    results: list[BatchItemAnswer]  # one per posted result, in order


class HistoryRow(TypedDict):
    """One finished iteration (``HistoryEntry``): its N returns and the update they made."""

    iteration: int
    returns: list[float]
    mean: float
    sd: float  # sample SD (ddof = 1) of the returns
    se: float  # SD / √N
    discarded: int  # samples that got weight 0 in the update
    baseline: float | None
    eta: list[float]  # η after the update
    sigma: list[float]  # σ after the update
    weights: list[float]
    note: str | None
    finished_at: float


SampleRow = TypedDict(
    "SampleRow",
    {
        "id": int,
        "experiment_id": int,
        "iteration": int,
        "index": int,
        "theta": list[float],
        "status": SampleStatus,
        "lease_agent": str | None,
        "lease_expires_at": float | None,
        "lease_count": int,
        "return": float | None,
        "agent": str | None,
        "answered_at": float | None,
        "has_trajectory": bool,
    },
)


class SampleDetail(SampleRow):
    metrics: dict[str, Any] | None
    trajectory: TrajectoryJSON | None


class SampleList(TypedDict):
    experiment_id: int
    iteration: int
    samples: list[SampleRow]


class RenewAnswer(TypedDict):
    id: int
    theta: list[float]
    iteration: int
    index: int
    lease_expires_at: float


class TelemetryBody(TypedDict):
    agent: str
    pose: dict[str, Any]  # e.g. {"phi": rad, "vartheta": rad, "px", "py", "psi"}
    t: float | None  # the agent's clock, seconds


class Health(TypedDict):
    status: Literal["ok"]
    schema_version: int


class Info(TypedDict):
    """``GET /api/info``: which store answers (results carry its id back) and its version."""

    store_id: str
    version: str


class MethodInfo(TypedDict):
    """One row of ``GET /api/methods``, the server's list of the methods it offers."""

    name: str
    summary: str
    options_schema: dict[str, Any]  # JSON schema of the method's options
    defaults: dict[str, Any]


Rejected = TypedDict(
    "Rejected",
    {
        "id": int,
        "sample_id": int,
        "iteration": int,
        "agent": str | None,
        "return": float,
        "reason": str,
        "received_at": float,
    },
)


# -- trajectories -------------------------------------------------------------------------------


# The dimensions a model declares, in SI units and with the paper's names (Appendix A.2).


class PendulumGeometry(TypedDict):
    kind: Literal["pendulum"]
    l: float  # noqa: E741 - the paper's name; m, pivot to the bob


class CartPoleGeometry(TypedDict):
    kind: Literal["cartpole"]
    l: float  # noqa: E741 - m, the pole's half length
    x_max: float  # m, the episode ends at |x| ≥ x_max (the track's ends)


class BalancerGeometry(TypedDict):
    kind: Literal["balancer"]
    r: float  # m, wheel radius
    l: float  # noqa: E741 - m, axle to the body's centre of mass
    h: float  # m, the bumper along the body from the axle
    phi_rest: float  # rad, the tilt at which the robot rests on its bumper
    phi_contact: float  # rad, the tilt beyond which the bumper touches the floor


class TargetGeometry(TypedDict):
    x: float  # m
    y: float  # m
    height: float  # m, the ball's centre above the floor
    radius: float  # m


class ApproachGeometry(TypedDict):
    kind: Literal["approach"]
    r: float
    l: float  # noqa: E741
    h: float
    phi_rest: float
    phi_contact: float
    track_width: float  # m, between the wheels' contact points
    target: TargetGeometry


Geometry = PendulumGeometry | CartPoleGeometry | BalancerGeometry | ApproachGeometry
GeometryKind = Literal["pendulum", "cartpole", "balancer", "approach"]


class TrajectoryJSON(TypedDict):
    """A decimated episode as agents post it and the dashboard replays it.

    ``fields`` names the columns of ``rows``; ``t`` holds each row's time in seconds;
    ``geometry`` the model's dimensions, so the dashboard poses the right model without
    guessing it from the field names (trajectories posted before it existed lack it).
    """

    task: str
    dt: float
    fields: list[str]
    t: list[float]
    rows: list[list[float]]
    meta: dict[str, Any]
    geometry: NotRequired[Geometry]


# -- the event stream ---------------------------------------------------------------------------


@dataclass(frozen=True)
class ServerEvent:
    """One server-sent event of ``GET /api/events``: its kind (``lease``, ``result``,
    ``update``, ``experiment``, ``telemetry``, ``reset``), its JSON data, and its id."""

    kind: str
    data: dict[str, Any]
    id: str | None = None
