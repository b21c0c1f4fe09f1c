"""Cart-pole balancing (paper: "Cart-Pole Balancing" and Appendix A.2).

A cart of mass m_c on a track carries a pole of mass m_p and half length l; the force
F = θᵀx on the cart, x = [x, ẋ, φ, φ̇], is clipped to ±10 N. Appendix A.2's equations of motion:

    φ̈ = (g sin φ (m_c + m_p) − (F + m_p l φ̇² sin φ) cos φ) / (4/3 l (m_c + m_p) − m_p l cos² φ)
    ẍ = (F − m_p l (φ̈ cos φ − φ̇² sin φ)) / (m_c + m_p)

The printed φ̈ has ``m_s`` in its numerator; no m_s is defined and the equation is the classic
cart-pole's (Barto, Sutton and Anderson 1983) multiplied through by m_c + m_p, where that mass
is the pole's, so m_s = m_p. φ > 0 tilts the pole towards +x, and F > 0 pushes the cart to +x.

Decisions where the paper leaves room:

* **Integration.** Explicit Euler with step dt = 0.02 s, as the benchmark implementations do
  (Gymnasium's ``CartPoleEnv`` with ``kinematics_integrator="euler"``): the positions move with
  the old velocities, the velocities with the old accelerations. The tests check one step
  against Gymnasium with the same constants.
* **Noise.** "Gaussian white noise with SDs of 0.001 [rad/s] and 0.01 [m/s] to the dynamics":
  after each Euler step, N(0, 0.01²) m/s is added to ẋ and N(0, 0.001²) rad/s to φ̇ — the units
  are velocities, so the noise is a velocity kick per control period.
* **Target region.** "The system starts within a random position and a random angle … until it
  reaches the target region of [−0.05, +0.05] rad and [−0.05, +0.05] m" describes the goal the
  controller is to bring the system to (Riedmiller et al., 2007, whose benchmark rewards the
  region), not a rule that ends the episode: stopping there would cut the return of the best
  controllers short, against "maximize the length of time that a movable cart is balancing a
  pole". Eq. 8's reward peaks at the region's centre, so the region needs no term of its own. The
  episode ends only at |x| ≥ 2.4 m, |φ| ≥ 0.7 rad (printed "|θ|": the pole angle) or 1000 steps.
* **Reward.** Eq. 8 with Q = I₄, R = 1, charged on the applied (clipped) force.
* **Start.** x₀ ~ U(−0.5, 0.5) m, φ₀ ~ U(−0.2, 0.2) rad, ẋ₀ = φ̇₀ = 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from agent.tasks.base import Array, BoolArray, IntArray, SimTask
from agent.tasks.spec import EpisodeSpec, ModelBase
from ephe.contract import task_defaults


@dataclass(frozen=True)
class CartPoleParams:
    """Appendix A.2's cart-pole and the task's protocol ("Cart-Pole Balancing")."""

    m_c: float = 1.0  # cart mass [kg]
    m_p: float = 0.1  # pole mass [kg]
    l: float = 0.5  # half length of the pole [m]  # noqa: E741 - the paper's name
    g: float = 9.81  # gravitational constant [m/s²]
    f_max: float = 10.0  # −10 N ≤ F ≤ +10 N
    dt: float = 0.02  # control period [s]
    max_steps: int = 1000  # 20 s
    x_max: float = 2.4  # terminated at |x| ≥ 2.4 m
    phi_max: float = 0.7  # terminated at |φ| ≥ 0.7 rad
    x0_max: float = 0.5  # x₀ ~ U(−0.5, 0.5) m
    phi0_max: float = 0.2  # φ₀ ~ U(−0.2, 0.2) rad
    sd_x_dot: float = 0.01  # process noise on ẋ [m/s] per step
    sd_phi_dot: float = 0.001  # process noise on φ̇ [rad/s] per step
    target_x: float = 0.05  # the goal region |x| ≤ 0.05 m ...
    target_phi: float = 0.05  # ... and |φ| ≤ 0.05 rad (a goal, not a stop rule)

    @property
    def total_mass(self) -> float:
        """m_c + m_p [kg]."""
        return self.m_c + self.m_p

    @property
    def pole_moment(self) -> float:
        """m_p l [kg m]."""
        return self.m_p * self.l


def step(state: Array, action: Array, params: CartPoleParams, kick: Array | None = None) -> Array:
    """x = [x, ẋ, φ, φ̇] after one explicit Euler step with force ``action[..., 0]``.

    ``state`` is ``(*batch, 4)``, ``action`` ``(*batch, 1)`` within ±f_max. ``kick``
    ``(*batch, 2)``, if given, is the process noise [Δẋ, Δφ̇] added to the new velocities (the
    model's noise); without it the step is noise-free.

    The whole step is this one function, and the derivative ẋ = [ẋ, ẍ, φ̇, φ̈] is assembled in
    one array so that x + dt ẋ is one operation on the whole state: at a batch of a few hundred
    the cost is the number of array operations, not their size (``python -m bench.task_speed``).
    """
    total_mass = params.total_mass
    pole_moment = params.pole_moment
    phi = state[..., 2]
    phi_dot = state[..., 3]
    force = action[..., 0]
    sin = np.sin(phi)
    cos = np.cos(phi)
    centripetal = phi_dot * phi_dot * sin  # φ̇² sin φ

    rate = np.empty(np.broadcast_shapes(state.shape, (*action.shape[:-1], 4)))
    rate[..., 0::2] = state[..., 1::2]  # the positions move with the old velocities
    phi_acc = rate[..., 3]
    # φ̈ of Appendix A.2 (m_s = m_p)
    np.divide(
        params.g * total_mass * sin - (force + pole_moment * centripetal) * cos,
        4.0 / 3.0 * params.l * total_mass - pole_moment * cos * cos,
        out=phi_acc,
    )
    # ẍ of Appendix A.2
    np.divide(force - pole_moment * (phi_acc * cos - centripetal), total_mass, out=rate[..., 1])

    rate *= params.dt
    rate += state  # x + dt ẋ: the velocities move with the old accelerations
    if kick is not None:
        rate[..., 1::2] += kick
    return rate


@dataclass(frozen=True)
class CartPoleModel(ModelBase):
    """The cart-pole world: reset, noisy Euler step, Eq. 8 reward, the paper's stop rules."""

    params: CartPoleParams = field(default_factory=CartPoleParams)

    def episode_spec(self) -> EpisodeSpec:
        p = self.params
        return EpisodeSpec(
            dt=p.dt,
            max_steps=p.max_steps,
            n_noise=2,  # column 0 drives ẋ, column 1 drives φ̇
            action_low=(-p.f_max,),
            action_high=(p.f_max,),
            trajectory_fields=("x", "x_dot", "phi", "phi_dot", "u"),
            geometry={"kind": "cartpole", "l": p.l, "x_max": p.x_max},
            # positions: twice the limits that end the episode (the last step moves x by
            # dt ẋ past them), as Gymnasium's CartPole bounds them; velocities unbounded
            observation_limits=(2.0 * p.x_max, math.inf, 2.0 * p.phi_max, math.inf),
        )

    @cached_property
    def _noise_sd(self) -> Array:
        return np.array([self.params.sd_x_dot, self.params.sd_phi_dot])

    @cached_property
    def _position_limits(self) -> Array:
        return np.array([self.params.x_max, self.params.phi_max])

    @cached_property
    def _start_low(self) -> Array:
        return np.array([-self.params.x0_max, -self.params.phi0_max])

    def reset(self, rngs: Sequence[np.random.Generator], episodes: IntArray) -> Array:
        # x₀ ~ U(−x0_max, x0_max), φ₀ ~ U(−φ0_max, φ0_max) as Generator.uniform computes them,
        # low + (high − low) u, with a row's two u drawn in one call: the same numbers as two
        # uniform calls, at a third of the cost per row (an autoresetting vector env resets
        # a few rows every step)
        u = np.empty((len(rngs), 2))
        for b, g in enumerate(rngs):
            g.random(out=u[b])
        state = np.zeros((len(rngs), 4))
        low = self._start_low
        state[:, 0::2] = low + (-low - low) * u
        return state

    def observe(self, state: Array, noise: Array) -> Array:
        return state

    def step(self, state: Array, action: Array, noise: Array) -> Array:
        return step(state, action, self.params, self._noise_sd * noise)

    def reward(self, state: Array, action: Array, obs: Array) -> Array:
        # Eq. 8 with Q = I₄, R = 1
        cost: Array = np.einsum("bi,bi->b", state, state)
        cost += action[:, 0] * action[:, 0]
        return np.exp(np.negative(cost, out=cost), out=cost)

    def terminated(self, state: Array, obs: Array) -> BoolArray:
        # |x| ≥ x_max or |φ| ≥ φ_max: both positions against their limits in one comparison
        beyond = np.abs(state[:, 0::2]) >= self._position_limits
        return np.logical_or(beyond[:, 0], beyond[:, 1])

    def trajectory_row(self, state: Array, action: Array, obs: Array) -> Array:
        return np.concatenate([state, action], axis=1)


class CartPolePolicy:
    """F = clip(θᵀx, −10, 10) N: the paper's linear policy and its force limit."""

    def __init__(self, params: CartPoleParams | None = None) -> None:
        self.params = CartPoleParams() if params is None else params

    @property
    def n_internal(self) -> int:
        return 0

    def initial_internal(self, thetas: Array) -> Array:
        return np.zeros((thetas.shape[0], 0))

    def act(self, thetas: Array, obs: Array, internal: Array, dt: float) -> tuple[Array, Array]:
        f_max = self.params.f_max
        force = np.einsum("bi,bi->b", thetas, obs)[:, None]
        np.minimum(force, f_max, out=force)
        np.maximum(force, -f_max, out=force)
        return force, internal


#: The paper's settings: σ₀ = 35 (EPHE, FEM), σ₀ = 5 (PGPE, NES), N = 20; PGPE/NES α_η = 1e-4,
#: α_σ = 1e-5; FEM forgetting rate 0.1 (declared in :mod:`ephe.contract.tasks`).
#:
#: η₀ = 0: the paper starts from "reasonable prior knowledge, which indicates a certain distance
#: from the optimal parameters" without giving it. θ = 0 pushes nothing and the pole falls within
#: about a second, so it is a start at a distance from any balancing gain; it also assumes no
#: sign of any gain, and a stabilizing gain (θ_φ above (m_c + m_p) g ≈ 11 N/rad, the LQR gain
#: about [1, 2.3, 32, 8]) lies within one to two σ₀ = 35 of it, so the EM methods find balancing
#: samples in their first iterations while PGPE and NES, with σ₀ = 5, must climb towards them —
#: the paper's Figure 4 ordering. ``max_iterations`` = 100 is ours; the paper states no limit.
DEFAULTS = task_defaults("cartpole")
PARAM_NAMES = DEFAULTS.param_names


def CartPoleTask(params: CartPoleParams | None = None) -> SimTask:
    """The ``"cartpole"`` task with the paper's parameters."""
    p = CartPoleParams() if params is None else params
    return SimTask(
        defaults=DEFAULTS,
        model=CartPoleModel(p),
        policy=CartPolePolicy(p),
    )
