"""Sagittal-plane dynamics of the two-wheeled smartphone balancer (paper, Appendix A.2).

The appendix's equations of motion cannot be used as printed (undefined m_c, sign errors in β
and in the friction terms, a damper that pulls on rebound, unit slips). This module implements
the model re-derived from its Lagrangian in ``docs/balancer-model.md``, which lists every
deviation from the appendix and its reason. In short:

* generalized coordinates q = (φ, ϑ): the body's tilt φ (rad, 0 = upright, + = pitched
  forward) and the wheels' rotation ϑ relative to the floor (rad, + = rolling forward), so
  the axle sits at x = r ϑ;
* mass matrix M(φ) = [[α, γ cos φ], [γ cos φ, β]] with α = I_p (the body about the axle),
  β = 2 I_w + (m_p + 2 m_w) r² and γ = m_p l r;
* generalized forces: gravity m_p g l sin φ on φ; the two motors' torque τ each,
  Q_τ = 2τ (+1, −1) on (φ, ϑ); axle friction b on each wheel's rotation ϑ̇ − φ̇ relative to
  the body; a unilateral spring–damper bumper at height h, on both sides of the body.

The motor sign: a motor's stator is the body, so its torque acts on the body and, reversed, on
its wheel. We count τ positive when it pitches the body forward (and drives the wheel
backward); with this sign the paper's stabilizer u = −Kx has positive gains, as its learned
k_φ, k_φ̇ are.

States are arrays shaped ``(*batch, 4)`` holding x = [φ, φ̇, ϑ, ϑ̇]; actions are ``(*batch, 1)``
holding each motor's torque command u (N·m), clipped to ±u_max (the motors' stall torque).
:func:`step` advances one control period with u held, by fixed fourth-order Runge–Kutta
sub-steps whose length is chosen from the bumper contact's natural frequency
(:attr:`BalancerParams.contact_frequency`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]

#: State columns.
PHI, PHI_DOT, VARTHETA, VARTHETA_DOT = 0, 1, 2, 3


@dataclass(frozen=True)
class BalancerParams:
    """Appendix A.2's parameters in SI units, the motors' limit and the integration settings.

    ``phi_0`` is the resting angle: the tilt at which the robot rests on its bumper under
    gravity (60° in the simulation task, 25° on the hardware). The appendix also names the
    bumper's contact angle φ₀; here the contact angle is derived from the resting angle so that
    resting at φ₀ is an exact equilibrium (:attr:`phi_contact`).
    """

    m_p: float = 0.354  # kg, robot body (phone, chassis, battery)
    m_w: float = 0.024  # kg, one wheel
    l: float = 0.06  # noqa: E741 - the paper's name; m, axle to the body's centre of mass
    r: float = 0.03  # m, wheel radius
    g: float = 9.81  # m/s²
    b: float = 1e-4  # kg m²/s, one wheel's axle friction, on its rotation relative to the body
    #: N/m. The paper gives 0.8869 N/mm (hardware section and appendix); 1 N/mm = 1000 N/m.
    k: float = 886.9
    h: float = 0.096  # m, bumper location along the body, from the axle
    #: N s/m, the damper on the spring's compression rate ΔL̇. The appendix prints
    #: "c = 0.05 N²/s" on a term c φ̇; that unit fits no damper, and a damper on φ̇ would pull
    #: on the rear bumper, so c is read as N s/m on ΔL̇ (docs/balancer-model.md).
    c: float = 0.05
    phi_0: float = math.radians(60.0)  # rad, resting angle on the bumper
    #: The spring arms are slid in ("a spring-armed balancer"); False leaves a plain
    #: two-wheeled inverted pendulum that falls flat.
    bumper: bool = True
    #: N·m, each motor's torque limit. The paper gives no motor data; 0.05 N·m is the stall
    #: torque of a small 5 V hub gearmotor and, with it, the paper's hardware θ stands the
    #: robot up and balances (docs/balancer-model.md, "Motors").
    u_max: float = 0.05
    dt: float = 0.02  # s, control period (the simulation task's 0.02 s)
    n_substeps: int = 8  # Runge–Kutta sub-steps per control period: 2.5 ms at dt = 0.02 s

    def __post_init__(self) -> None:
        if self.n_substeps < 1:
            raise ValueError("n_substeps must be at least 1")
        if self.dt <= 0.0:
            raise ValueError("dt must be positive")
        # cos φ_c = cos φ₀ + m_p g l / (k h²) must be a cosine of an angle in [0, φ₀).
        if (
            self.bumper
            and not math.cos(self.phi_0) + self.bumper_load / (self.k * self.h**2) <= 1.0
        ):
            raise ValueError(
                f"no bumper contact angle rests the robot at {math.degrees(self.phi_0):.1f}°: "
                "the resting angle is too small for this spring"
            )

    # -- inertia -------------------------------------------------------------------------------
    @property
    def I_w(self) -> float:
        """kg m², one wheel about its axle, a uniform disc: ½ m_w r²."""
        return 0.5 * self.m_w * self.r**2

    @property
    def I_p(self) -> float:
        """kg m², the body about the AXLE: (4/3) m_p l², a uniform bar of length 2l on its end.

        (4/3) m l² is the end-axis inertia of a bar whose centre lies l from that end; about its
        own centre the bar has (1/3) m_p l². So the appendix's α = I_p + m_p l² would count the
        parallel-axis term twice; here α = I_p.
        """
        return 4.0 / 3.0 * self.m_p * self.l**2

    @property
    def alpha(self) -> float:
        """kg m², M_φφ: the body's inertia about the axle, I_p."""
        return self.I_p

    @property
    def beta(self) -> float:
        """kg m², M_ϑϑ: both wheels' spin plus the whole robot's translation, 2I_w + (m_p+2m_w)r².

        The appendix prints β = 2I_w − m_p r² − 2m_c r² with an undefined m_c; m_c is the wheel
        mass m_w, and every term is kinetic energy, hence positive.
        """
        return 2.0 * self.I_w + (self.m_p + 2.0 * self.m_w) * self.r**2

    @property
    def gamma(self) -> float:
        """kg m², the coupling M_φϑ = γ cos φ with γ = m_p l r."""
        return self.m_p * self.l * self.r

    # -- bumper --------------------------------------------------------------------------------
    @property
    def bumper_load(self) -> float:
        """N·m, m_p g l: the gravity torque at 90°, which the bumper carries a share of."""
        return self.m_p * self.g * self.l

    @property
    def phi_contact(self) -> float:
        """rad, the tilt beyond which the bumper presses on the floor (on either side).

        At rest on the bumper, gravity's torque m_p g l sin φ₀ balances the spring's
        k h (cos φ_c − cos φ₀) · h sin φ₀, so cos φ_c = cos φ₀ + m_p g l / (k h²).
        """
        return math.acos(min(1.0, math.cos(self.phi_0) + self.bumper_load / (self.k * self.h**2)))

    @property
    def rest_compression(self) -> float:
        """m, the spring's compression ΔL at rest: m_p g l / (k h)."""
        return self.bumper_load / (self.k * self.h)

    @property
    def contact_frequency(self) -> float:
        """rad/s, an upper bound on the bumper contact's natural frequency.

        The contact's torsional stiffness is at most k h² (the bumper arm square to the
        spring), and the least inertia the tilt presents is the Schur complement det M / β at
        φ = 0, so ω_c ≤ sqrt(k h² β / det M(0)) ≈ 113 rad/s for the paper's values. Classical
        Runge–Kutta is stable for ω h < 2.8 and its energy error per contact falls as (ω h)⁴;
        the 2.5 ms sub-step gives ω_c h ≈ 0.28 (tests/agent/test_balancer_dynamics.py bounds
        the resulting energy error).
        """
        det0 = self.alpha * self.beta - self.gamma**2
        return math.sqrt(self.k * self.h**2 * self.beta / det0)

    @property
    def h_sub(self) -> float:
        """s, the integration sub-step dt / n_substeps."""
        return self.dt / self.n_substeps


#: rad, up to which cos φ is taken as √(1 − sin² φ): 75°, beyond the deepest bumper
#: compression (a drop from upright reaches about 69°), where the square root's error is
#: still a few ulps (it grows as sin φ / cos φ towards 90°)
SQRT_COS_LIMIT = 5.0 * math.pi / 12.0


def sin_cos(phi: Array) -> tuple[Array, Array]:
    """(sin φ, cos φ), with cos φ = √(1 − sin² φ) while every |φ| ≤ 75°.

    The trigonometric functions are most of the cost of a step (32 evaluations of the
    accelerations per control period); the square root costs a tenth of a cosine and agrees
    with it to within 2·10⁻¹⁵ (relative) on that range. Each tilt beyond it takes the cosine
    itself, element by element: the choice is the row's own, so a row's value is the same
    whatever batch it is computed in (the choice was once the whole batch's, so one tilted row
    changed every other row's last bits). A batch with no tilt beyond computes no cosine.
    """
    sin_phi = np.sin(phi)
    cos_phi = np.sqrt(1.0 - sin_phi * sin_phi)
    beyond = np.abs(phi) > SQRT_COS_LIMIT
    if beyond.any():
        return sin_phi, np.where(beyond, np.cos(phi), cos_phi)
    return sin_phi, cos_phi


@dataclass(frozen=True)
class _Coefficients:
    """The constants of the equations of motion, computed once per :func:`step` call."""

    alpha: float
    beta: float
    gamma: float
    alpha_beta: float
    load: float
    h: float
    k: float
    c_h: float
    h_cos_contact: float
    b: float

    @staticmethod
    def of(p: BalancerParams) -> _Coefficients:
        return _Coefficients(
            alpha=p.alpha,
            beta=p.beta,
            gamma=p.gamma,
            alpha_beta=p.alpha * p.beta,
            load=p.bumper_load,
            h=p.h,
            k=p.k if p.bumper else 0.0,
            c_h=p.c * p.h if p.bumper else 0.0,
            h_cos_contact=p.h * math.cos(p.phi_contact) if p.bumper else -p.h,
            b=p.b,
        )

    def accelerations(
        self, phi: Array, phi_dot: Array, vartheta_dot: Array, tau: Array
    ) -> tuple[Array, Array]:
        sin_phi, cos_phi = sin_cos(phi)
        # Both motors: 2τ on the body (+φ) and −2τ on the wheels; both axles' friction
        # +2b ω_rel on the body and −2b ω_rel on the wheels, ω_rel = ϑ̇ − φ̇ (power −2b ω_rel²).
        drive = 2.0 * (tau + self.b * (vartheta_dot - phi_dot))
        # The bumper (see bumper_force): ΔL = h cos φ_c − h cos φ, ΔL̇ = h sin φ φ̇.
        dl = self.h_cos_contact - self.h * cos_phi
        push = self.k * dl + self.c_h * sin_phi * phi_dot
        force = np.maximum(push, 0.0) * (dl > 0.0)
        f_phi = (self.load - force * self.h) * sin_phi + drive
        f_vartheta = self.gamma * sin_phi * phi_dot**2 - drive
        m12 = self.gamma * cos_phi
        inv_det = 1.0 / (self.alpha_beta - m12 * m12)
        phi_ddot = (self.beta * f_phi - m12 * f_vartheta) * inv_det
        vartheta_ddot = (self.alpha * f_vartheta - m12 * f_phi) * inv_det
        return phi_ddot, vartheta_ddot


def _check(state: Array, action: Array) -> tuple[Array, Array]:
    x = np.asarray(state, dtype=np.float64)
    u = np.asarray(action, dtype=np.float64)
    if x.shape[-1:] != (4,):
        raise ValueError(f"balancer state must be shaped (*batch, 4), got {x.shape}")
    if u.shape != (*x.shape[:-1], 1):
        raise ValueError(f"balancer action must be shaped {(*x.shape[:-1], 1)}, got {u.shape}")
    return x, u


def bumper_compression(phi: Array, params: BalancerParams) -> Array:
    """m, ΔL = h (cos φ_c − cos φ): positive while the bumper is pressed into the floor.

    Without the bumper (``params.bumper`` False) the compression is −∞: never in contact.
    """
    if not params.bumper:
        return np.full(np.shape(phi), -np.inf)
    return np.asarray(params.h * (math.cos(params.phi_contact) - np.cos(phi)), dtype=np.float64)


def bumper_force(phi: Array, phi_dot: Array, params: BalancerParams) -> Array:
    """N, the floor's push on the bumper: max(0, kΔL + cΔL̇) while in contact, else 0.

    The contact is unilateral: the floor only pushes. On a fast rebound, where the damper's
    term would outweigh the spring's, the force is zero instead of a pull (the appendix's
    F_s = kΔL + cφ̇ would pull the body back onto the floor).
    """
    dl = bumper_compression(phi, params)
    if not params.bumper:
        return np.zeros(np.shape(phi))
    push = params.k * dl + params.c * params.h * np.sin(phi) * phi_dot
    return np.asarray(np.where(dl > 0.0, np.maximum(push, 0.0), 0.0), dtype=np.float64)


def in_contact(phi: Array, params: BalancerParams) -> Array:
    """1.0 where the bumper touches the floor, else 0.0."""
    return np.asarray(bumper_compression(phi, params) > 0.0, dtype=np.float64)


def accelerations(state: Array, action: Array, params: BalancerParams) -> Array:
    """(φ̈, ϑ̈) ``(*batch, 2)`` from M(φ) q̈ = f(q, q̇, u), the 2×2 M inverted in closed form."""
    x, u = _check(state, action)
    tau = np.clip(u[..., 0], -params.u_max, params.u_max)
    phi_ddot, vartheta_ddot = _Coefficients.of(params).accelerations(
        x[..., PHI], x[..., PHI_DOT], x[..., VARTHETA_DOT], tau
    )
    return np.stack([phi_ddot, vartheta_ddot], axis=-1)


def step(state: Array, action: Array, params: BalancerParams) -> Array:
    """Advance x = [φ, φ̇, ϑ, ϑ̇] (``(*batch, 4)``) by one control period with u held.

    Classical fourth-order Runge–Kutta in ``params.n_substeps`` fixed sub-steps. The bumper's
    spring force is continuous (it grows from zero with the compression), so the scheme keeps
    its accuracy through impacts.
    """
    x, u = _check(state, action)
    coef = _Coefficients.of(params)
    accel = coef.accelerations
    phi, phi_dot = x[..., PHI], x[..., PHI_DOT]
    vartheta, vartheta_dot = x[..., VARTHETA], x[..., VARTHETA_DOT]
    tau = np.clip(u[..., 0], -params.u_max, params.u_max)
    h = params.h_sub
    half = 0.5 * h
    sixth = h / 6.0
    for _ in range(params.n_substeps):
        a1, c1 = accel(phi, phi_dot, vartheta_dot, tau)
        pd2, vd2 = phi_dot + half * a1, vartheta_dot + half * c1
        a2, c2 = accel(phi + half * phi_dot, pd2, vd2, tau)
        pd3, vd3 = phi_dot + half * a2, vartheta_dot + half * c2
        a3, c3 = accel(phi + half * pd2, pd3, vd3, tau)
        pd4, vd4 = phi_dot + h * a3, vartheta_dot + h * c3
        a4, c4 = accel(phi + h * pd3, pd4, vd4, tau)
        phi = phi + sixth * (phi_dot + 2.0 * (pd2 + pd3) + pd4)
        vartheta = vartheta + sixth * (vartheta_dot + 2.0 * (vd2 + vd3) + vd4)
        phi_dot = phi_dot + sixth * (a1 + 2.0 * (a2 + a3) + a4)
        vartheta_dot = vartheta_dot + sixth * (c1 + 2.0 * (c2 + c3) + c4)
    return np.stack([phi, phi_dot, vartheta, vartheta_dot], axis=-1)


def energy(state: Array, params: BalancerParams) -> Array:
    """J: kinetic + gravitational (zero at axle height) + the bumper spring's stored energy."""
    x = np.asarray(state, dtype=np.float64)
    p = params
    phi, phi_dot, vartheta_dot = x[..., PHI], x[..., PHI_DOT], x[..., VARTHETA_DOT]
    kinetic = 0.5 * (
        p.alpha * phi_dot**2
        + 2.0 * p.gamma * np.cos(phi) * phi_dot * vartheta_dot
        + p.beta * vartheta_dot**2
    )
    potential = p.bumper_load * np.cos(phi)
    spring = 0.5 * p.k * np.maximum(bumper_compression(phi, p), 0.0) ** 2 if p.bumper else 0.0
    return np.asarray(kinetic + potential + spring, dtype=np.float64)


def resting_state(params: BalancerParams, side: float = 1.0) -> Array:
    """The robot at rest on its front (``side`` > 0) or rear bumper: [±φ₀, 0, 0, 0]."""
    return np.array([math.copysign(params.phi_0, side), 0.0, 0.0, 0.0])
