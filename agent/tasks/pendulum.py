"""Pendulum swing-up with limited torque (paper: "Pendulum Swing Up with Limited Torque", A.2).

The pendulum obeys ``m l² φ̈ = −μ φ̇ + m g l sin φ + u`` (Appendix A.2) with φ = 0 upright, the
maximum of the reward. The torque ``u = 5 tanh(θᵀΦ(x))`` is bounded by 5 N·m, less than the
maximal load torque m g l = 9.81 N·m, so the controller must pump energy by swinging (the paper:
"a linear state feedback policy failed to achieve the task"). Φ are 16×16 normalized radial basis
functions over x = [φ, φ̇] (the paper's Φ_k), θ their 256 weights.

Decisions where the paper leaves room:

* **Integration.** One classical Runge-Kutta 4 step per 0.02 s control period, the torque held
  (zero-order hold). The fastest motion the task allows is |φ̇| < 4π rad/s, i.e. at most 0.25 rad
  per step, and the small-swing period is 2π√(l/g) ≈ 2 s; RK4's local error there is of order
  (0.25)⁵/120 ≈ 1e-5 and far less in the swing: the energy of the frictionless, unforced
  pendulum drifts by less than 1e-5 J over 2000 steps of swinging and by about 4e-4 J of 72 J
  spinning at the speed limit (the tests bound it by 1e-3 J), and with friction it falls at
  every step. Explicit Euler would pump energy into the swing and change the task.
* **Angle.** The world keeps φ wrapped into [−π, π) after each step, so the observation, the
  reward's ``xᵀQx`` and the trajectory use the angle to upright, not the number of turns.
* **Basis functions.** Centres on a 16×16 grid: φ at −π + 2πi/16 (i = 0…15, the circle's grid,
  spacing π/8; [−π, π) because −π and π are the same angle) and φ̇ at −4π + 8πj/15 (j = 0…15,
  spacing 8π/15, the grid ending at the termination speed ±4π). ``s_k = diag(1/Δφ, 1/Δφ̇)``
  with Δ the grid spacing, so a neighbour's centre is one unit away (weight e⁻¹) and the grid
  covers the state space without holes. The angle difference φ − c_k is wrapped, so Φ is
  periodic in φ. With a diagonal ``s_k`` the normalized 2-D basis factorizes into the outer
  product of two normalized 1-D bases, which is how it is computed (32 exponentials a state,
  not 256).
* **Parameter names.** ``w_ii_jj`` is the weight of the basis function centred at angle index
  ``ii`` and velocity index ``jj``; θ is the 16×16 weight grid in row-major order.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from agent.tasks.base import Array, BoolArray, IntArray, SimTask
from agent.tasks.spec import EpisodeSpec, ModelBase
from ephe.contract import TaskDefaults, task_defaults
from ephe.contract.tasks import PENDULUM_GRID

TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class PendulumParams:
    """Appendix A.2's pendulum and the task's protocol ("Pendulum Swing Up with Limited Torque")."""

    m: float = 1.0  # pendulum mass [kg]
    l: float = 1.0  # pendulum length [m]  # noqa: E741 - the paper's name
    mu: float = 0.01  # coefficient of friction [kg m²/s]
    g: float = 9.81  # gravitational constant [m/s²]
    u_max: float = 5.0  # torque limit [N·m]: u = 5 tanh(θᵀΦ(x))
    dt: float = 0.02  # control period [s]
    max_steps: int = 1000  # 20 s
    phi_dot_max: float = 4.0 * np.pi  # terminated when |φ̇| ≥ 4π [rad/s]
    phi0_max: float = np.pi  # φ₀ ~ U(−π, π), φ̇₀ = 0
    n_phi: int = 16  # basis functions along φ
    n_phi_dot: int = 16  # basis functions along φ̇

    @property
    def inertia(self) -> float:
        """m l² [kg m²], the left-hand side's coefficient."""
        return self.m * self.l**2

    @property
    def max_load_torque(self) -> float:
        """m g l [N·m]: gravity's torque at the horizontal, more than ``u_max``."""
        return self.m * self.g * self.l

    @property
    def n_features(self) -> int:
        return self.n_phi * self.n_phi_dot

    @property
    def phi_centres(self) -> Array:
        """Basis centres along φ: the 16-point grid of the circle [−π, π)."""
        return -np.pi + TWO_PI * np.arange(self.n_phi) / self.n_phi

    @property
    def phi_dot_centres(self) -> Array:
        """Basis centres along φ̇: 16 points from −4π to 4π, the termination speeds."""
        return np.linspace(-self.phi_dot_max, self.phi_dot_max, self.n_phi_dot)

    @property
    def phi_width(self) -> float:
        """1/s along φ: the grid spacing 2π/16."""
        return TWO_PI / self.n_phi

    @property
    def phi_dot_width(self) -> float:
        """1/s along φ̇: the grid spacing 8π/15."""
        return 2.0 * self.phi_dot_max / (self.n_phi_dot - 1)


def wrap_angle(phi: Array) -> Array:
    """φ mapped into [−π, π)."""
    return np.asarray((phi + np.pi) % TWO_PI - np.pi, dtype=np.float64)


def energy(state: Array, params: PendulumParams) -> Array:
    """E = ½ m l² φ̇² + m g l cos φ [J]; conserved when μ = 0 and u = 0."""
    phi, phi_dot = state[..., 0], state[..., 1]
    return np.asarray(
        0.5 * params.inertia * phi_dot**2 + params.max_load_torque * np.cos(phi), dtype=np.float64
    )


def step(state: Array, action: Array, params: PendulumParams) -> Array:
    """x = [φ, φ̇] after one control period with torque ``action[..., 0]`` held (RK4).

    ``state`` is ``(*batch, 2)``, ``action`` ``(*batch, 1)``. φ is not wrapped here: this is the
    continuous motion, and the energy tests integrate it as such.
    """
    dt = params.dt
    inv_inertia = 1.0 / params.inertia
    gravity = params.max_load_torque * inv_inertia  # g / l
    friction = params.mu * inv_inertia
    drive = action[..., 0] * inv_inertia
    phi = state[..., 0]
    omega = state[..., 1]

    # φ̈ = (−μφ̇ + mgl sin φ + u) / (ml²), Appendix A.2
    k1_phi = omega
    k1_omega = gravity * np.sin(phi) - friction * omega + drive
    k2_phi = omega + 0.5 * dt * k1_omega
    k2_omega = gravity * np.sin(phi + 0.5 * dt * k1_phi) - friction * k2_phi + drive
    k3_phi = omega + 0.5 * dt * k2_omega
    k3_omega = gravity * np.sin(phi + 0.5 * dt * k2_phi) - friction * k3_phi + drive
    k4_phi = omega + dt * k3_omega
    k4_omega = gravity * np.sin(phi + dt * k3_phi) - friction * k4_phi + drive

    out = np.empty(np.broadcast_shapes(state.shape, (*action.shape[:-1], 2)))
    out[..., 0] = phi + (dt / 6.0) * (k1_phi + 2.0 * (k2_phi + k3_phi) + k4_phi)
    out[..., 1] = omega + (dt / 6.0) * (k1_omega + 2.0 * (k2_omega + k3_omega) + k4_omega)
    return out


def _column_sums(values: Array) -> Array:
    """Σ_k values[k] in a fixed order, the same for every column whatever the batch.

    ``values.sum(axis=0)`` adds a single column pairwise but many columns sequentially, so the
    last bit of a row's value would depend on the batch it runs in.
    """
    total: Array = values[0].copy()
    for row in values[1:]:
        total += row
    return total


def rbf_factors(obs: Array, params: PendulumParams) -> tuple[Array, Array]:
    """The normalized 1-D bases along φ ``(B, 16)`` and φ̇ ``(B, 16)``; Φ is their outer product.

    exp(−‖s_kᵀ(x − c_k)‖²) = exp(−(Δφ_k/w_φ)²)·exp(−(Δφ̇_k/w_φ̇)²) for a diagonal s_k, and the
    normalizing sum over the grid factorizes the same way.

    Computed centre-major, ``(16, B)``, and returned transposed: the normalizing sums then run
    over the leading axis, 15 vector additions, where a sum along a row of 16 costs numpy a
    reduction loop per row (5× slower at B = 400). Each column is computed on its own, so a
    row's value does not depend on the batch.
    """
    # In place where possible: at a few hundred rows these (16, B) temporaries are large enough
    # that allocating each one costs as much as the arithmetic.
    phi = wrap_angle(obs[:, 0])
    # φ − c_k for φ and c_k both in [−π, π) lies in (−2π, 2π); subtracting the nearest multiple
    # of 2π gives the angle's shortest way, in [−π, π] (cheaper than a second modulo).
    a = phi - params.phi_centres[:, None]
    turns = np.rint(a * (1.0 / TWO_PI))
    turns *= TWO_PI
    a -= turns
    a *= 1.0 / params.phi_width
    np.square(a, out=a)
    np.negative(a, out=a)
    np.exp(a, out=a)
    a /= _column_sums(a)
    phi_dot = obs[:, 1]
    width = params.phi_dot_width
    b = phi_dot - params.phi_dot_centres[:, None]
    b *= 1.0 / width
    np.square(b, out=b)
    # Far outside the grid (an episode past its termination keeps moving) every exp(−d²) would
    # underflow to 0 and the quotient be 0/0. Shifting the exponents by the nearest centre's
    # (the grid's end, there; inside the grid no exponent underflows and no shift is needed)
    # keeps the quotient exact.
    outside = np.maximum(np.abs(phi_dot) - params.phi_dot_max, 0.0) * (1.0 / width)
    b -= outside * outside
    np.negative(b, out=b)
    np.exp(b, out=b)
    b /= _column_sums(b)
    return a.T, b.T


def rbf_features(obs: Array, params: PendulumParams) -> Array:
    """Φ(x) ``(B, 256)`` of the paper's normalized RBF, ordered like the weights ``w_ii_jj``."""
    a, b = rbf_factors(obs, params)
    return (a[:, :, None] * b[:, None, :]).reshape(obs.shape[0], -1)


@dataclass(frozen=True)
class PendulumModel(ModelBase):
    """The pendulum world: reset, RK4 step, reward, termination. No noise."""

    params: PendulumParams = field(default_factory=PendulumParams)

    def episode_spec(self) -> EpisodeSpec:
        p = self.params
        return EpisodeSpec(
            dt=p.dt,
            max_steps=p.max_steps,
            n_noise=0,
            action_low=(-p.u_max,),
            action_high=(p.u_max,),
            trajectory_fields=("phi", "phi_dot", "u"),
            geometry={"kind": "pendulum", "l": p.l},
            # φ is kept wrapped; |φ̇| < 4π until the step that ends the episode, which adds
            # at most dt (g/l + μ 4π/(m l²) + u_max/(m l²)) ≈ 0.3 rad/s: 8π bounds it
            observation_limits=(np.pi, 2.0 * p.phi_dot_max),
        )

    def reset(self, rngs: Sequence[np.random.Generator], episodes: IntArray) -> Array:
        # x₀ = [φ₀, 0] with φ₀ uniform on (−π, π) [the paper]
        limit = self.params.phi0_max
        phi0 = np.array([g.uniform(-limit, limit) for g in rngs], dtype=np.float64)
        return np.stack([phi0, np.zeros_like(phi0)], axis=1)

    def observe(self, state: Array, noise: Array) -> Array:
        return state

    def step(self, state: Array, action: Array, noise: Array) -> Array:
        nxt = step(state, action, self.params)
        nxt[:, 0] = wrap_angle(nxt[:, 0])
        return nxt

    def reward(self, state: Array, action: Array, obs: Array) -> Array:
        # Eq. 8 with Q = I₂, R = 1 on the wrapped angle
        cost = state[:, 0] ** 2 + state[:, 1] ** 2 + action[:, 0] ** 2
        return np.exp(-cost)

    def terminated(self, state: Array, obs: Array) -> BoolArray:
        return np.asarray(np.abs(state[:, 1]) >= self.params.phi_dot_max)

    def trajectory_row(self, state: Array, action: Array, obs: Array) -> Array:
        return np.concatenate([state, action], axis=1)


class PendulumPolicy:
    """u = u_max · tanh(θᵀΦ(x)), θ the 16×16 basis weights (the paper)."""

    def __init__(self, params: PendulumParams | None = None) -> None:
        self.params = PendulumParams() if params is None else params

    @property
    def n_internal(self) -> int:
        return 0

    def initial_internal(self, thetas: Array) -> Array:
        return np.zeros((thetas.shape[0], 0))

    def act(self, thetas: Array, obs: Array, internal: Array, dt: float) -> tuple[Array, Array]:
        p = self.params
        a, b = rbf_factors(obs, p)
        # θᵀΦ = Σ_i a_i Σ_j θ_ij b_j as two stacked matrix products over contiguous rows: no
        # (B, 16, 16) temporary, and each row's product is computed alone, so a row's value does
        # not depend on the batch it is computed in (batch-equals-single holds bit for bit).
        weights = thetas.reshape(thetas.shape[0], p.n_phi, p.n_phi_dot)
        inner = np.matmul(weights, np.ascontiguousarray(b)[:, :, None])
        activation = np.matmul(np.ascontiguousarray(a)[:, None, :], inner)[:, 0, 0]
        return p.u_max * np.tanh(activation)[:, None], internal


def param_names(params: PendulumParams | None = None) -> tuple[str, ...]:
    p = PendulumParams() if params is None else params
    return tuple(f"w_{i:02d}_{j:02d}" for i in range(p.n_phi) for j in range(p.n_phi_dot))


def defaults(params: PendulumParams | None = None) -> TaskDefaults:
    """The paper's settings (:mod:`ephe.contract.tasks`): η₀ = 0, σ₀ = 1 "for each algorithm",
    N = 20; PGPE/NES α_η = 1e-3, α_σ = 1e-4; FEM forgetting rate 0.05.

    ``max_iterations`` = 100 is ours: the paper compares the methods over the first iterations
    of learning (Figures 2 and 3) and states no limit; 100 iterations of N = 20 episodes is 2000
    episodes a run. Another basis grid than the paper's 16 × 16 keeps these settings, with one
    η₀ and σ₀ entry per basis function.
    """
    paper = task_defaults("pendulum")
    p = PendulumParams() if params is None else params
    if (p.n_phi, p.n_phi_dot) == PENDULUM_GRID:
        return paper
    n = p.n_features
    return replace(
        paper,
        param_names=param_names(p),
        eta0=(paper.eta0[0],) * n,
        sigma0=(paper.sigma0[0],) * n,
        sigma0_gradient=(paper.sigma0_gradient[0],) * n,
    )


def PendulumTask(params: PendulumParams | None = None) -> SimTask:
    """The ``"pendulum"`` task with the paper's parameters."""
    p = PendulumParams() if params is None else params
    return SimTask(
        defaults=defaults(p),
        model=PendulumModel(p),
        policy=PendulumPolicy(p),
    )
