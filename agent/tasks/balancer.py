"""The simulated standing-up and balancing task (paper, "Standing Up and Balancing of
Two-Wheeled Smartphone Robot"; task id ``balancer``).

The robot starts at rest on its bumper at 60°, must bounce off it, stand up and balance, under
Figure 6's switching controller with θ = [k_φ, k_φ̇, k_ϑ, k_ϑ̇, φ_s, ω, β] in SI units (gains in
N·m per rad, rad/s; φ_s in rad; ω in rad/s; β in N·m per rad). Control period 0.02 s, 1,000
steps, observation noise of SD 0.01 on every state variable, reward Eq. 8 with
Q = diag(1, 1, 0, 1) (ϑ not weighed) and R = 1.
The physics is :mod:`agent.tasks.balancer_dynamics`; the settings' sources are in
``docs/balancer-model.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from agent.tasks.balancer_dynamics import (
    PHI,
    PHI_DOT,
    Array,
    BalancerParams,
    in_contact,
    resting_state,
    step,
)
from agent.tasks.base import BoolArray, IntArray, SimTask
from agent.tasks.robot import PAPER_THETA, PHI_S_DEG, balancer_geometry, torque_per_command
from agent.tasks.spec import EpisodeSpec, ModelBase
from agent.tasks.switching_controller import cpg_initial_state, switching_control
from ephe.contract import task_defaults

TASK_ID = "balancer"
TRAJECTORY_FIELDS = ("phi", "phi_dot", "vartheta", "vartheta_dot", "u", "bumper")


def _from_hardware(
    k_phi: float, k_phi_dot: float, k_vartheta_dot: float, omega: float, beta: float
) -> tuple[float, float, float, float, float]:
    """The hardware's (k_φ, k_φ̇, k_ϑ̇, ω, β) in this task's units (docs/balancer-model.md).

    The robot's stabilizer −(k_φ φ[deg] + k_φ̇ φ̇ + k_ϑ̇ (e_L + e_R)) with encoder rates
    e = −(ϑ̇ − φ̇) (rad/s) is, in torque, −g (k_φ (180/π) φ + (k_φ̇ + 2k_ϑ̇) φ̇ − 2k_ϑ̇ ϑ̇);
    the CPG's state and β scale by the same g = N·m per command unit, ω is rad/s in both.
    """
    g = torque_per_command()
    return (
        g * k_phi * 180.0 / math.pi,
        g * (k_phi_dot + 2.0 * k_vartheta_dot),
        -2.0 * g * k_vartheta_dot,
        omega,
        g * beta,
    )


#: N·m s/rad, k_ϑ̇ of the discrete-time LQR of the linearized robot at this task's 0.02 s
#: period for the reward's weights (Q = I on [φ, φ̇, ϑ̇], R = 1); its full gain is
#: [0.1384, 0.01195, 0.00214] (tests/agent/test_balancer_tasks.py recomputes it).
LQR_K_VARTHETA_DOT = 0.00214


def prior() -> tuple[tuple[float, ...], tuple[float, ...]]:
    """η₀ and σ₀ "based on the prior knowledge" (docs/balancer-model.md, "Learning settings").

    η₀: k_φ, k_φ̇, ω, β from the paper's learned hardware θ = [248.66, 1007.23, −8.51, −5.85,
    17.15] in this task's units, φ_s = 20° (the hardware's fixed threshold), k_ϑ = 0 (the
    reward does not weigh ϑ) and k_ϑ̇ from the linear-quadratic design: the robot's k_ϑ̇
    converts to 2.1e-4, with which this task's 50 Hz loop lets the wheels settle only over
    ~6 s (its slowest mode decays by 0.9967 per step), since the robot at 200 Hz earned its
    reward on the tilt alone. σ₀: the hardware σ₀ = [100, 200, 20, 20, 20] converted alike;
    k_ϑ takes k_ϑ̇'s, and φ_s, whose σ the paper does not give, 10° (half its value).
    """
    k_phi, k_phi_dot, _, omega, beta = _from_hardware(*PAPER_THETA)
    g = torque_per_command()
    eta0 = (k_phi, k_phi_dot, 0.0, LQR_K_VARTHETA_DOT, math.radians(PHI_S_DEG), omega, beta)
    sigma0 = (
        g * 100.0 * 180.0 / math.pi,
        g * 200.0,
        2.0 * g * 20.0,
        2.0 * g * 20.0,
        math.radians(10.0),
        20.0,
        g * 20.0,
    )
    return tuple(float(v) for v in eta0), tuple(float(v) for v in sigma0)


def default_params() -> BalancerParams:
    """The simulation task's robot: resting at 60°, 0.02 s control period, 2.5 ms sub-steps."""
    return BalancerParams(phi_0=math.radians(60.0), dt=0.02, n_substeps=8)


@dataclass(frozen=True)
class BalancerModel(ModelBase):
    """The simulated robot as an :class:`~agent.tasks.base.EpisodeModel`.

    The reward is Eq. 8 on the true state x_t and the command u_t as the policy emitted it:
    exp(−xᵀQx − uᵀRu) with Q = diag(1, 1, 0, 1) and R = 1. The wheel angle ϑ is the robot's
    position, which this task (unlike the cart-pole's "in the center of a track") does not ask
    to hold; its rate ϑ̇ does enter, so a balanced robot must also stop. u is in N·m: within
    the motors' ±0.05 N·m the control cost stays below 3·10⁻³; it only bites on commands far
    beyond the motors' reach.
    """

    params: BalancerParams = field(default_factory=default_params)
    obs_noise_sd: float = 0.01
    episode_steps: int = 1000
    q_diag: tuple[float, float, float, float] = (1.0, 1.0, 0.0, 1.0)
    r_weight: float = 1.0

    def episode_spec(self) -> EpisodeSpec:
        return EpisodeSpec(
            dt=self.params.dt,
            max_steps=self.episode_steps,
            n_noise=4,
            action_low=(-self.params.u_max,),
            action_high=(self.params.u_max,),
            trajectory_fields=TRAJECTORY_FIELDS,
            geometry=balancer_geometry(self.params),
        )

    def reset(self, rngs: Sequence[np.random.Generator], episodes: IntArray) -> Array:
        # Every episode starts at rest on the front bumper at φ₀; its noise makes it differ.
        return np.tile(resting_state(self.params), (len(rngs), 1))

    def observe(self, state: Array, noise: Array) -> Array:
        return state + self.obs_noise_sd * noise

    def step(self, state: Array, action: Array, noise: Array) -> Array:
        return step(state, action, self.params)

    def reward(self, state: Array, action: Array, obs: Array) -> Array:
        # xᵀQx + uᵀRu as Eq. 8 reads it, term by term in a fixed order: each row's arithmetic
        # is its own (a matrix product over the batch let BLAS pick kernels by the batch's size
        # and layout, so a row's last bit depended on the batch it was computed in).
        q = self.q_diag
        cost = q[0] * state[:, 0] ** 2
        for i in (1, 2, 3):
            cost += q[i] * state[:, i] ** 2
        cost += self.r_weight * action[:, 0] ** 2
        return np.asarray(np.exp(-cost), dtype=np.float64)

    def terminated(self, state: Array, obs: Array) -> BoolArray:
        # The paper names no stop condition: the bumper keeps the robot from falling over.
        return np.zeros(state.shape[0], dtype=bool)

    def trajectory_row(self, state: Array, action: Array, obs: Array) -> Array:
        bumper = in_contact(state[:, PHI], self.params)
        return np.column_stack([state, action[:, 0], bumper])


@dataclass(frozen=True)
class BalancerPolicy:
    """Figure 6's switching controller on the observed state; the CPG is its internal state."""

    cpg_amplitude: float = 0.05  # N·m, the motors' full-scale torque (switching_controller)

    @property
    def n_internal(self) -> int:
        return 2

    def initial_internal(self, thetas: Array) -> Array:
        return cpg_initial_state(thetas.shape[0], self.cpg_amplitude)

    def act(self, thetas: Array, obs: Array, internal: Array, dt: float) -> tuple[Array, Array]:
        u, cpg, _ = switching_control(
            gains=thetas[:, 0:4],
            features=obs,
            phi=obs[:, PHI],
            phi_dot=obs[:, PHI_DOT],
            phi_s=thetas[:, 4],
            omega=thetas[:, 5],
            beta=thetas[:, 6],
            cpg=internal,
            dt=dt,
        )
        return u[:, None], cpg


#: The paper's settings (:mod:`ephe.contract.tasks`): N = 20, FEM forgetting rate 0.2, σ₀
#: smaller for PGPE and NES. The paper gives this task neither PGPE/NES's σ₀ (only "smaller")
#: nor their learning rates. σ₀ for them is the EM methods' times the cart-pole's ratio 5/35;
#: the rates α_η = 10⁻³, α_σ = 10⁻⁴ won a sweep over the paper's sets {10⁻³, 10⁻⁴, 10⁻⁵}²
#: (docs/balancer-model.md, "Learning settings"). η₀ and σ₀ are :func:`prior`'s.
DEFAULTS = task_defaults(TASK_ID)
PARAM_NAMES = DEFAULTS.param_names


def BalancerTask() -> SimTask:
    """The ``balancer`` task with the paper's settings."""
    return SimTask(
        defaults=DEFAULTS,
        model=BalancerModel(),
        policy=BalancerPolicy(cpg_amplitude=default_params().u_max),
    )
