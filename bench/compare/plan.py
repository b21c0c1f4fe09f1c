"""What the comparison runs: its tasks (with their protocols and success criteria) and methods.

Success is decided per iteration of a run:

* the simulated benchmarks (pendulum, cart-pole, balancer) take :mod:`bench.reproduce`'s
  criterion: the iteration's mean return over its N samples reaches the task's threshold
  (``TASK_PLANS``), i.e. the search distribution as a whole, exploration included, performs;
* the hardware protocols in simulation take the paper's: "a successful learning [is] when the
  agent found the hyperparameters that achieved successful episodes within five iterations".
  A θ's episode succeeds when its return reaches the threshold below (with several episodes
  per θ, their mean does); a run has succeeded by an iteration once any θ up to it did.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from bench.reproduce.figures import TASK_PLANS, Line
from ephe.contract.tasks import DEFAULT_METHOD

Rule = Literal["mean", "found"]

#: the episode budgets every table reports (those within a task's run)
BUDGETS = (100, 200, 300, 400, 800)
#: the hardware protocols' "within five iterations"
HARDWARE_ITERATIONS = 5


@dataclass(frozen=True)
class CompareTask:
    key: str
    task_id: str
    budget: int  # episodes per run
    quick_budget: int
    rule: Rule
    success_return: float
    meaning: str
    #: experiment body fields of this protocol (n_per_iteration, episodes_per_theta)
    overrides: Mapping[str, Any] = field(default_factory=dict)
    #: methods run by default (None: all of METHOD_LINES)
    default_methods: tuple[str, ...] | None = None

    @property
    def hardware(self) -> bool:
        return self.rule == "found"


def _sim(key: str, budget: int, methods: tuple[str, ...]) -> CompareTask:
    plan = TASK_PLANS[key]
    return CompareTask(
        key,
        key,
        budget,
        40,
        "mean",
        plan.success_return,
        plan.success_meaning,
        default_methods=methods,
    )


#: the lab's default method (``ephe.contract``), the line every goal is checked on
OURS = DEFAULT_METHOD
#: the method the collapse study takes apart (its options are the remedies)
_REMEDIES = "ephe-iw-ab-mean"

#: the methods of the comparison: the paper's, the gradient methods at their best (SyS-PGPE,
#: SNES: no learning-rate sweep), CMA-ES, and the EM weightings with reuse (``ephe-iw-*``)
_LINES: tuple[Line, ...] = (
    Line("ephe-ab-mean", "EPHE-AB-mean", "ephe-ab-mean"),
    Line("ephe-cw", "EPHE-CW", "ephe-cw"),
    Line("ephe-rw", "EPHE-RW", "ephe-rw"),
    Line("ephe-k", "EPHE-K", "ephe-k"),
    Line("ephe-fixed", "EPHE fixed baseline", "ephe-fixed"),
    Line("ephe-ab-sd", "EPHE-AB mean − 1 SD", "ephe-ab-sd"),
    Line("pgpe", "PGPE", "pgpe"),
    Line("nes", "NES", "nes"),
    Line("sys-pgpe", "SyS-PGPE", "sys-pgpe"),
    Line("snes", "SNES", "snes"),
    Line("fem", "FEM", "fem"),
    Line("cma-es", "CMA-ES", "cma-es"),
    Line("ephe-iw-ab-mean", "EPHE-IW-AB-mean", "ephe-iw-ab-mean"),
    Line("ephe-iw-k", "EPHE-IW-K", "ephe-iw-k"),
    Line("ephe-iw-cw", "EPHE-IW-CW", "ephe-iw-cw"),
    Line("ephe-iw-rw", "EPHE-IW-RW", "ephe-iw-rw"),
    Line("ephe-iw-fixed", "EPHE-IW fixed", "ephe-iw-fixed"),
    Line("ephe-cw-mirrored", "EPHE-CW mirrored", "ephe-cw-mirrored"),
)
METHOD_LINES: tuple[Line, ...] = (
    _LINES
    if any(line.key == OURS for line in _LINES)
    else (*_LINES, Line(OURS, OURS.upper(), OURS))
)

#: the collapse study: EPHE-AB-mean's update with one remedy at a time (``--methods`` names)
ABLATION_LINES: tuple[Line, ...] = (
    Line(
        "iw-no-remedy",
        "AB-mean through the pool, no remedy",
        _REMEDIES,
        {"history": 0, "min_kept": 1.0, "sigma_floor_ratio": 0.0},
    ),
    Line("iw-reuse-only", "reuse only", _REMEDIES, {"min_kept": 1.0, "sigma_floor_ratio": 0.0}),
    Line(
        "iw-min-kept-only", "min_kept 8 only", _REMEDIES, {"history": 0, "sigma_floor_ratio": 0.0}
    ),
    Line("iw-floor-only", "σ floor 0.02 σ₀ only", _REMEDIES, {"history": 0, "min_kept": 1.0}),
    Line("iw-min-kept-3", "EPHE-IW-AB-mean with min_kept 3", _REMEDIES, {"min_kept": 3.0}),
    Line("iw-history-4", "EPHE-IW-AB-mean with history 4", _REMEDIES, {"history": 4}),
    Line("iw-kl", "EPHE-IW-AB-mean with a KL bound 0.5", _REMEDIES, {"kl_bound": 0.5}),
)

ALL_LINES: dict[str, Line] = {line.key: line for line in (*METHOD_LINES, *ABLATION_LINES)}


def label_of(key: str) -> str:
    """A line's label in tables and legends, marked when it is the lab's default method."""
    label = ALL_LINES[key].label if key in ALL_LINES else key
    return f"{label} (ours)" if key == OURS else label


#: what every simulated benchmark runs by default (the others: ``--methods``): the paper's
#: methods, the gradient methods both as the paper ran them and at their best, FEM, CMA-ES,
#: ours, the previous default (EPHE-IW-AB-mean) and EPHE-CW through the reuse pool
_SIM_METHODS = tuple(dict.fromkeys((
    "ephe-ab-mean", "ephe-cw", "ephe-rw", "ephe-k", "pgpe", "nes", "sys-pgpe", "snes", "fem",
    "cma-es", OURS, "ephe-iw-ab-mean", "ephe-iw-cw",
)))  # fmt: skip
#: the collapse study run by default on cart-pole: one remedy at a time
_ABLATION_DEFAULT = ("iw-no-remedy", "iw-reuse-only", "iw-min-kept-only")
#: the hardware protocols' episodes are 60 s long (12,000 steps): the paper's pair (EPHE-AB,
#: PGPE), PGPE at its best, EPHE-CW, ours and the previous default; the rest with
#: ``--methods``. Not EPHE-K: it weights by the raw return, which must be > 0 (Eq. 2), and an
#: episode that never stands up earns exactly 0 (the learner refuses it)
_HARDWARE_METHODS = tuple(
    dict.fromkeys(
        ("ephe-ab-mean", "ephe-cw", "pgpe", "sys-pgpe", OURS, "ephe-iw-ab-mean", "ephe-iw-cw")
    )
)

TASKS: dict[str, CompareTask] = {
    "pendulum": _sim("pendulum", 300, _SIM_METHODS),
    "cartpole": _sim("cartpole", 800, (*_SIM_METHODS, *_ABLATION_DEFAULT)),
    "balancer": _sim("balancer", 200, _SIM_METHODS),
    "balancer-hw": CompareTask(
        "balancer-hw",
        "balancer-hw",
        50,
        30,
        "found",
        10_000.0,
        "an episode succeeds when the robot is upright (|φ| ≤ 5°, |φ̇| ≤ 173°/s, the reward's "
        "region) for at least 50 of its 60 s: it has stood up and kept balancing",
        default_methods=_HARDWARE_METHODS,
    ),
    "approach": CompareTask(
        "approach",
        "approach",
        100,
        40,
        "found",
        9_000.0,
        "an episode succeeds when it earns ≥ 9,000 of 12,000: standing, the ball centred and "
        "near 5 dm for three quarters of the minute (the hand-tuned θ earns 11,300–11,900)",
        default_methods=_HARDWARE_METHODS,
    ),
    "approach-x4": CompareTask(
        "approach-x4",
        "approach",
        100,
        40,
        "found",
        9_000.0,
        "as approach, each θ over the four starts X1–X4 (episodes_per_theta = 4, 5 θ per "
        "update of 20 episodes); a θ succeeds when its mean over the four does",
        overrides={"n_per_iteration": 5, "episodes_per_theta": 4},
        default_methods=("ephe-ab-mean", "ephe-cw", OURS),
    ),
}
