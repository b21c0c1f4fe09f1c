"""The paper's tasks as the lab names them, and the settings the paper states for each.

The learner server is task-agnostic, the agents run the tasks and the dashboard creates
experiments on them; all three read these rows, so a task's η₀, σ₀, N and options are written
once. Rows, in the paper's order of presentation:

* ``pendulum``, ``cartpole``: "Pendulum Swing Up with Limited Torque" and "Cart-Pole
  Balancing" (η₀, σ₀ for the EM methods and for PGPE/NES, N = 20, the PGPE/NES learning rates,
  FEM's forgetting rate). The paper states no iteration limit; 100 is the lab's.
* ``balancer``: "Standing Up and Balancing of Two-Wheeled Smartphone Robot": N = 20, FEM's
  forgetting rate 0.2. The paper initializes it "based on the prior knowledge" without printing
  η₀ or σ₀; they are the paper's learned hardware θ converted to the simulation's torque units
  (docs/balancer-model.md, "Learning settings"; ``tests/agent/test_balancer_tasks.py``
  recomputes them from the robot's physics).
* ``balancer-hw``: "Standing Up and Balancing Task Experimental Setting": η₀ = 0,
  σ₀ = [100, 200, 20, 20, 20], N = 10 episodes per update, 10 iterations, PGPE's best learning
  rates α_η = 5·10⁻⁶, α_σ = 3·10⁻⁵; one σ₀ for both methods, as the paper gives one.
* ``approach``: "Vision-Based Approaching Task Experimental Setting": the 14 parameters in the
  paper's order, η₀ and σ₀ as printed (σ₀'s "2, 000" is 2000, for k_cL and k_cR), N = 20,
  10 iterations, PGPE α_η = α_σ = 10⁻⁵.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Final, Literal

from ephe.contract.body import experiment_body
from ephe.contract.wire import ExperimentBody

TaskId = Literal["pendulum", "cartpole", "balancer", "balancer-hw", "approach"]

#: Method names whose search distribution starts narrow (``sigma0_gradient``): the paper's
#: gradient methods, PGPE and NES at its learning rates ("PGPE uses small initial variance to
#: approximate the gradient more precisely while EPHE uses large initial variance to explore the
#: parameter space"). The other gradient methods, ``sys-pgpe`` and ``snes``, are not in it: their
#: steps are normalized (the returns by the best so far, or ranks) and multiplicative in σ, so
#: they need no narrow start, and they learn faster from the EM methods' wide σ₀ (cart-pole, 20
#: runs, iteration 40: 20/20 and 19/20 runs at a mean of 500 from σ₀ = 35, 5/20 and 11/20 from
#: σ₀ = 5; docs/methods.md, "Gradient methods at their best").
GRADIENT_METHODS: Final = frozenset({"pgpe", "nes"})

#: The lab's default method (``ephe-agent run`` without ``--method``, the demo): EPHE-CW on
#: mirrored samples with a σ floor, late results reused (server/strategies/mirrored_cw.py),
#: chosen by and measured against every method in docs/results/compare/.
DEFAULT_METHOD: Final = "ephe-cw-mirrored"


@dataclass(frozen=True)
class TaskDefaults:
    """The paper's experimental settings for one task, from which experiments are created."""

    task: str
    title: str
    param_names: tuple[str, ...]
    eta0: tuple[float, ...]
    sigma0: tuple[float, ...]  # for the EM methods (EPHE family, FEM) and CMA-ES
    sigma0_gradient: tuple[float, ...]  # for PGPE and NES
    n_per_iteration: int
    max_iterations: int
    #: per-method options the paper states for this task (learning rates, forgetting rate)
    method_options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    #: optional per-parameter bounds {"lower": [...], "upper": [...], "mode": "resample"|"clip"}
    bounds: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        dim = len(self.param_names)
        if not (len(self.eta0) == len(self.sigma0) == len(self.sigma0_gradient) == dim):
            raise ValueError(f"task {self.task!r}: η₀ and σ₀ need {dim} values each")

    def sigma0_for(self, method: str) -> tuple[float, ...]:
        return self.sigma0_gradient if method in GRADIENT_METHODS else self.sigma0

    def experiment_body(
        self,
        method: str,
        *,
        name: str | None = None,
        max_iterations: int | None = None,
        n_per_iteration: int | None = None,
        seed: int | None = None,
        tags: Sequence[str] | None = None,
        note: str | None = None,
    ) -> ExperimentBody:
        """The ``POST /api/experiments`` body that starts ``method`` on this task as the paper
        did; the keyword arguments override the paper's settings (``tags``, ``note``: its
        labels)."""
        return experiment_body(
            name=name or f"{self.task} {method}",
            task=self.task,
            method=method,
            param_names=self.param_names,
            eta0=self.eta0,
            sigma0=self.sigma0_for(method),
            n_per_iteration=n_per_iteration or self.n_per_iteration,
            options=self.method_options.get(method, {}),
            max_iterations=max_iterations or self.max_iterations,
            seed=seed,
            bounds=self.bounds,
            tags=tags,
            note=note,
        )


def _gradient_rates(alpha_eta: float, alpha_sigma: float) -> dict[str, float]:
    return {"alpha_eta": alpha_eta, "alpha_sigma": alpha_sigma}


#: 16 × 16 normalized RBFs over (φ, φ̇): ``w_ii_jj`` weighs the basis centred at angle index
#: ii and velocity index jj (agent/tasks/pendulum.py).
PENDULUM_GRID: Final = (16, 16)


def _pendulum() -> TaskDefaults:
    n_phi, n_phi_dot = PENDULUM_GRID
    names = tuple(f"w_{i:02d}_{j:02d}" for i in range(n_phi) for j in range(n_phi_dot))
    n = len(names)
    gradient = _gradient_rates(1e-3, 1e-4)
    return TaskDefaults(
        task="pendulum",
        title="Pendulum swing-up with limited torque",
        param_names=names,
        eta0=(0.0,) * n,
        sigma0=(1.0,) * n,
        sigma0_gradient=(1.0,) * n,
        n_per_iteration=20,
        max_iterations=100,
        method_options={"pgpe": gradient, "nes": dict(gradient), "fem": {"forgetting": 0.05}},
    )


def _cartpole() -> TaskDefaults:
    gradient = _gradient_rates(1e-4, 1e-5)
    return TaskDefaults(
        task="cartpole",
        title="Cart-pole balancing",
        param_names=("theta_x", "theta_x_dot", "theta_phi", "theta_phi_dot"),
        eta0=(0.0,) * 4,
        sigma0=(35.0,) * 4,
        sigma0_gradient=(5.0,) * 4,
        n_per_iteration=20,
        max_iterations=100,
        method_options={"pgpe": gradient, "nes": dict(gradient), "fem": {"forgetting": 0.1}},
    )


#: η₀ of the simulated balancer: k_φ, k_φ̇ (N·m per rad, per rad/s), k_ϑ, k_ϑ̇, φ_s (rad),
#: ω (rad/s), β (N·m s/rad), from the paper's learned hardware θ (see the module's docstring).
BALANCER_ETA0: Final = (
    0.17808960667153814, 0.012377625000000001, 0.0, 0.00214,
    0.3490658503988659, -5.85, 0.000214375,
)  # fmt: skip
#: σ₀ of the simulated balancer: the hardware σ₀ = [100, 200, 20, 20, 20] converted alike;
#: k_ϑ takes k_ϑ̇'s, and φ_s, whose σ the paper does not give, 10° (half its value).
BALANCER_SIGMA0: Final = (
    0.0716197243913529, 0.0025, 0.0005, 0.0005, 0.17453292519943295, 20.0, 0.00025,
)  # fmt: skip


def _balancer() -> TaskDefaults:
    rates = _gradient_rates(1e-3, 1e-4)
    return TaskDefaults(
        task="balancer",
        title="Smartphone balancer: standing up and balancing (simulation)",
        param_names=(
            "k_phi",
            "k_phi_dot",
            "k_vartheta",
            "k_vartheta_dot",
            "phi_s",
            "omega",
            "beta",
        ),
        eta0=BALANCER_ETA0,
        sigma0=BALANCER_SIGMA0,
        # PGPE and NES start "smaller": the EM methods' σ₀ times the cart-pole's 5/35.
        sigma0_gradient=tuple(s * 5.0 / 35.0 for s in BALANCER_SIGMA0),
        n_per_iteration=20,
        max_iterations=20,
        method_options={"fem": {"forgetting": 0.2}, "pgpe": rates, "nes": dict(rates)},
    )


def _balancer_hw() -> TaskDefaults:
    sigma0 = (100.0, 200.0, 20.0, 20.0, 20.0)
    return TaskDefaults(
        task="balancer-hw",
        title="Smartphone balancer: standing up and balancing (hardware)",
        param_names=("k_phi", "k_phi_dot", "k_vartheta_dot", "omega", "beta"),
        eta0=(0.0,) * 5,
        sigma0=sigma0,
        sigma0_gradient=sigma0,
        n_per_iteration=10,
        max_iterations=10,
        method_options={"pgpe": _gradient_rates(5e-6, 3e-5)},
    )


#: The approach task's initial search distribution, "based on the optimal parameters" of the
#: standing task, and its σ₀ (for EPHE-AB and PGPE alike): k_φ, k_φ̇, k_φ̈ (left, right),
#: ref (left, right), k_c, k_d (left, right), ω, β.
APPROACH_ETA0: Final = (
    250.0, 1000.0, -9.0, 250.0, 1000.0, -9.0, 200.0, 200.0, 0.0, 0.0, 0.0, 0.0, -6.0, 17.0,
)  # fmt: skip
APPROACH_SIGMA0: Final = (
    50.0, 50.0, 10.0, 50.0, 50.0, 10.0, 500.0, 500.0, 2000.0, 100.0, 2000.0, 100.0, 10.0, 10.0,
)  # fmt: skip


def _approach() -> TaskDefaults:
    return TaskDefaults(
        task="approach",
        title="Smartphone balancer: approaching a visual target (hardware)",
        param_names=(
            "k_phi_L",
            "k_phi_dot_L",
            "k_phi_ddot_L",
            "k_phi_R",
            "k_phi_dot_R",
            "k_phi_ddot_R",
            "ref_L",
            "ref_R",
            "k_c_L",
            "k_d_L",
            "k_c_R",
            "k_d_R",
            "omega",
            "beta",
        ),
        eta0=APPROACH_ETA0,
        sigma0=APPROACH_SIGMA0,
        sigma0_gradient=APPROACH_SIGMA0,
        n_per_iteration=20,
        max_iterations=10,
        # the paper ran only PGPE beside EPHE-AB on the robot, so only its rates are given;
        # they are its best for this task, from its sets {10⁻⁶, 10⁻⁵, 10⁻⁴}²
        method_options={"pgpe": _gradient_rates(1e-5, 1e-5)},
    )


#: Task id → the paper's settings, in the paper's order of presentation.
TASK_DEFAULTS: Final[Mapping[str, TaskDefaults]] = MappingProxyType(
    {d.task: d for d in (_pendulum(), _cartpole(), _balancer(), _balancer_hw(), _approach())}
)
#: The ids an experiment's ``"task"`` may name for the lab's own tasks.
TASK_IDS: Final[tuple[str, ...]] = tuple(TASK_DEFAULTS)


def task_defaults(task_id: str) -> TaskDefaults:
    """The paper's settings for ``task_id``; KeyError naming the known ids otherwise."""
    try:
        return TASK_DEFAULTS[task_id]
    except KeyError:
        raise KeyError(f"unknown task {task_id!r}; known tasks: {', '.join(TASK_IDS)}") from None
