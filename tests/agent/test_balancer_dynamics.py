"""The balancer's physics against invariants: energy, equilibria, the unilateral bumper."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from agent.tasks.balancer_dynamics import (
    SQRT_COS_LIMIT,
    BalancerParams,
    accelerations,
    bumper_compression,
    bumper_force,
    energy,
    in_contact,
    resting_state,
    sin_cos,
    step,
)

SIM = BalancerParams(phi_0=math.radians(60.0), dt=0.02, n_substeps=8)
HW = BalancerParams(phi_0=math.radians(25.0), dt=0.005, n_substeps=2)
#: J, the integrator's error in one control period of free flight (Runge–Kutta, 2.5 ms): far
#: below what an impact's damper removes (~10⁻⁴ J), so a rise beyond it is a real energy gain.
STEP_TOL = 1e-9


def rollout(params: BalancerParams, x0: np.ndarray, n: int, u: float = 0.0) -> np.ndarray:
    """States x_0..x_n ``(n + 1, *x0.shape)`` with the torque u held."""
    xs = [np.asarray(x0, dtype=float)]
    action = np.full((*xs[0].shape[:-1], 1), u)
    for _ in range(n):
        xs.append(step(xs[-1], action, params))
    return np.array(xs)


def linearization(params: BalancerParams, x0: np.ndarray) -> np.ndarray:
    """ẋ = J (x − x0) about x0 with u = 0, by central differences."""

    def f(x: np.ndarray) -> np.ndarray:
        acc = accelerations(x[None], np.zeros((1, 1)), params)[0]
        return np.array([x[1], acc[0], x[3], acc[1]])

    eps = 1e-7
    cols = []
    for i in range(4):
        d = np.zeros(4)
        d[i] = eps
        cols.append((f(x0 + d) - f(x0 - d)) / (2 * eps))
    return np.column_stack(cols)


# -- parameters --------------------------------------------------------------------------------


def test_parameters_are_the_appendix_values_in_si_units() -> None:
    p = BalancerParams()
    assert p.k == pytest.approx(0.8869 * 1000.0)  # 0.8869 N/mm
    assert p.I_w == pytest.approx(0.5 * 0.024 * 0.03**2)
    assert p.alpha == pytest.approx(4.0 / 3.0 * 0.354 * 0.06**2)  # I_p about the axle
    assert p.beta == pytest.approx(2 * p.I_w + (0.354 + 2 * 0.024) * 0.03**2)
    assert p.gamma == pytest.approx(0.354 * 0.06 * 0.03)
    # The mass matrix is positive definite at every tilt.
    assert p.alpha * p.beta - p.gamma**2 > 0


@pytest.mark.parametrize("rest_deg", [60.0, 25.0])
def test_contact_angle_makes_the_resting_angle_an_equilibrium(rest_deg: float) -> None:
    p = replace(SIM, phi_0=math.radians(rest_deg))
    # Static balance of gravity and spring: k h² (cos φ_c − cos φ₀) = m_p g l.
    lhs = p.k * p.h**2 * (math.cos(p.phi_contact) - math.cos(p.phi_0))
    assert lhs == pytest.approx(p.m_p * p.g * p.l)
    assert p.phi_contact < p.phi_0
    assert bumper_compression(np.array(p.phi_0), p) == pytest.approx(p.rest_compression)
    for side in (1.0, -1.0):
        acc = accelerations(resting_state(p, side)[None], np.zeros((1, 1)), p)
        np.testing.assert_allclose(acc, 0.0, atol=1e-9)


def test_too_small_a_resting_angle_is_refused() -> None:
    # cos φ_c = cos φ₀ + m g l / (k h²) > 1 has no solution: the spring cannot rest the robot
    # at 5°, it would have to be pressed in before touching the floor.
    with pytest.raises(ValueError, match="resting angle"):
        BalancerParams(phi_0=math.radians(5.0))


def test_sub_step_resolves_the_contact_frequency() -> None:
    for params in (SIM, HW):
        assert params.contact_frequency * params.h_sub < 0.3
    # The bound holds for the linearized contact at rest at either angle.
    for rest_deg in (25.0, 60.0):
        p = replace(SIM, phi_0=math.radians(rest_deg), b=0.0, c=0.0)
        eig = np.linalg.eigvals(linearization(p, resting_state(p)))
        assert np.max(np.abs(eig.imag)) <= p.contact_frequency
        np.testing.assert_allclose(eig.real, 0.0, atol=1e-6)  # undamped: pure oscillation


def appendix_accelerations(x: np.ndarray, torque: float, p: BalancerParams) -> np.ndarray:
    """Appendix A.2's printed (ϑ̈, φ̈), with exactly the corrections docs/balancer-model.md lists.

    Printed: denominators αβ + m_p²l²r²cos²φ, numerators with (T_R + T_L), F_s h, 2bϑ̇. The
    corrections: β = −(2I_w + m_p r² + 2m_w r²) (the printed 2I_w − m_p r² − 2m_c r² has m_c
    undefined and 2I_w's sign flipped), α = I_p (I_p is about the axle), the friction's 2bϑ̇
    replaced by −2b(ϑ̇ − φ̇) (it acts on the wheel's rotation relative to the body), and
    F_s the unilateral spring–damper force.
    """
    phi, phi_dot, _, vartheta_dot = x
    m_p, ell, r, g, h = p.m_p, p.l, p.r, p.g, p.h
    alpha = p.I_p
    beta = -(2 * p.I_w + m_p * r**2 + 2 * p.m_w * r**2)
    t = 2.0 * torque
    f_s = float(bumper_force(np.array(phi), np.array(phi_dot), p))
    fric = -(vartheta_dot - phi_dot)  # stands where the appendix prints ϑ̇
    c, s_ = math.cos(phi), math.sin(phi)
    den = alpha * beta + m_p**2 * ell**2 * r**2 * c**2
    vartheta_ddot = (
        (alpha + m_p * ell * r * c) * t
        + m_p**2 * ell**2 * r * g * s_ * c
        - m_p * ell * r * alpha * phi_dot**2 * s_
        - m_p * ell * r * s_ * c * f_s * h
        - 2 * p.b * fric * (m_p * ell * r * c + alpha)
    ) / den
    phi_ddot = (
        (beta - m_p * ell * r * c) * t
        + m_p**2 * ell**2 * r**2 * phi_dot**2 * s_ * c
        + m_p * ell * beta * g * s_
        - beta * s_ * f_s * h
        + 2 * p.b * fric * (m_p * ell * r * c - beta)
    ) / den
    return np.array([phi_ddot, vartheta_ddot])


@settings(max_examples=100, deadline=None)
@given(
    x=hnp.arrays(np.float64, 4, elements=st.floats(-1.5, 1.5)),
    torque=st.floats(-0.05, 0.05),
)
def test_the_derived_equations_are_the_appendix_ones_corrected(
    x: np.ndarray, torque: float
) -> None:
    x = x * np.array([1.0, 5.0, 1.0, 20.0])
    ours = accelerations(x[None], np.array([[torque]]), SIM)[0]
    np.testing.assert_allclose(ours, appendix_accelerations(x, torque, SIM), rtol=1e-9, atol=1e-9)


def test_the_appendix_friction_as_printed_would_add_energy() -> None:
    # The appendix's mass matrix is that of the floor-relative ϑ (the test above), and in it the
    # friction enters like a motor torque −2bϑ̇, whose power is −2bϑ̇ (φ̇ − ϑ̇). For a robot
    # rolling forward with its body still that is +2bϑ̇² > 0: it would speed the robot up.
    p, phi_dot, vartheta_dot = SIM, 0.0, 1.0
    printed_power = -2 * p.b * vartheta_dot * (phi_dot - vartheta_dot)
    assert printed_power > 0.0
    # Ours acts on the relative rotation and its power −2b(ϑ̇ − φ̇)² is never positive.
    x = np.array([[0.2, phi_dot, 0.0, vartheta_dot]])
    with_b = accelerations(x, np.zeros((1, 1)), p)[0]
    without_b = accelerations(x, np.zeros((1, 1)), replace(p, b=0.0))[0]
    m = np.array([[p.alpha, p.gamma * math.cos(0.2)], [p.gamma * math.cos(0.2), p.beta]])
    friction_force = m @ (with_b - without_b)
    power = friction_force @ np.array([phi_dot, vartheta_dot])
    assert power == pytest.approx(-2 * p.b * (vartheta_dot - phi_dot) ** 2)


# -- energy ------------------------------------------------------------------------------------


def test_energy_is_conserved_without_friction_torque_and_bumper() -> None:
    p = replace(SIM, b=0.0, bumper=False)
    # Falls from 0.3 rad through the floor-less half plane and swings for 5 s.
    xs = rollout(p, np.array([0.3, 0.0, 0.0, 0.0]), 250)
    e = energy(xs, p)
    assert np.max(np.abs(xs[:, 0])) > math.pi / 2  # it really swung down
    assert np.max(np.abs(e - e[0])) < 2e-5  # J, of 0.20 J


def test_the_bumper_spring_stores_energy_and_gives_it_back() -> None:
    p = replace(SIM, b=0.0, c=0.0)
    xs = rollout(p, np.array([0.01, 0.0, 0.0, 0.0]), 250)
    e = energy(xs, p)
    assert in_contact(xs[:, 0], p).sum() > 10  # several impacts
    # Runge–Kutta's error through the stiff contacts: below 0.5 % of the energy over 5 s.
    assert np.max(np.abs(e - e[0])) < 1e-3


@pytest.mark.parametrize("bumper", [True, False])
@pytest.mark.parametrize("x0", [[0.01, 0.0, 0.0, 0.0], [1.0, -3.0, 0.0, 8.0]])
def test_friction_and_damper_only_remove_energy(bumper: bool, x0: list[float]) -> None:
    p = replace(SIM, bumper=bumper)
    xs = rollout(p, np.array(x0), 500)
    e = energy(xs, p)
    assert np.all(np.diff(e) <= STEP_TOL)
    assert e[-1] < e[0] - 1e-3  # and they do remove some


def test_axle_friction_alone_removes_energy() -> None:
    p = replace(SIM, c=0.0)
    e = energy(rollout(p, np.array([0.01, 0.0, 0.0, 0.0]), 250), p)
    assert np.all(np.diff(e) <= STEP_TOL)
    assert e[-1] < e[0] - 1e-3


def test_the_damper_alone_removes_energy() -> None:
    p = replace(SIM, b=0.0)
    e = energy(rollout(p, np.array([0.01, 0.0, 0.0, 0.0]), 250), p)
    # The damper's force jumps to c ΔL̇ at touch-down, which costs Runge–Kutta its order within
    # that one sub-step: up to ~5·10⁻⁶ J there, against ~10⁻⁴ J the damper takes per impact.
    assert np.all(np.diff(e) <= 1e-5)
    assert e[-1] < e[0] - 1e-3


# -- equilibria --------------------------------------------------------------------------------


def test_upright_is_an_unstable_equilibrium() -> None:
    p = SIM
    upright = np.zeros(4)
    np.testing.assert_allclose(accelerations(upright[None], np.zeros((1, 1)), p), 0.0)
    # Frictionless linearization: the tilt's unstable root λ² = m_p g l β / det M(0).
    lam = math.sqrt(p.bumper_load * p.beta / (p.alpha * p.beta - p.gamma**2))
    eig = np.linalg.eigvals(linearization(replace(p, b=0.0), upright))
    assert np.max(eig.real) == pytest.approx(lam, rel=1e-5)
    # The whole model, friction included: a 10⁻⁶ rad tilt grows a thousandfold in 0.5 s.
    xs = rollout(p, np.array([1e-6, 0.0, 0.0, 0.0]), 25)
    assert xs[-1, 0] > 1e-3


@pytest.mark.parametrize("rest_deg", [60.0, 25.0])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_the_robot_comes_to_rest_on_the_bumper_at_the_resting_angle(
    rest_deg: float, side: float
) -> None:
    p = replace(SIM, phi_0=math.radians(rest_deg))
    x0 = resting_state(p, side) + np.array([side * math.radians(3.0), 0.0, 0.0, 0.0])
    xs = rollout(p, x0, 500)  # 10 s
    tail = xs[-100:, 0]  # the last 2 s
    assert np.max(np.abs(tail - side * p.phi_0)) < math.radians(0.5)
    assert np.all(in_contact(tail, p) == 1.0)


# -- the stiff, unilateral contact ---------------------------------------------------------------


def test_dropped_from_upright_the_contact_stays_stable_and_shallow() -> None:
    p = SIM
    xs = rollout(p, np.array([0.01, 0.0, 0.0, 0.0]), 500)
    e = energy(xs, p)
    assert np.all(np.isfinite(xs))
    assert np.all(np.diff(e) <= STEP_TOL)  # no energy blow-up
    # All the energy in the spring bounds the compression: ½ k ΔL² ≤ E₀ (potential ≥ 0 here).
    depth = np.max(bumper_compression(xs[:, 0], p))
    assert 0.0 < depth < math.sqrt(2.0 * e[0] / p.k)
    # It ends at rest on a bumper at the resting angle.
    assert abs(abs(xs[-1, 0]) - p.phi_0) < math.radians(1.0)


def test_the_sub_step_matches_a_much_finer_integration_through_an_impact() -> None:
    x0 = np.array([0.01, 0.0, 0.0, 0.0])
    coarse = rollout(SIM, x0, 20)  # 0.4 s: the fall and the first impact
    fine = rollout(replace(SIM, n_substeps=64), x0, 20)
    assert in_contact(coarse[:, 0], SIM).sum() > 0
    np.testing.assert_allclose(coarse[:, [0, 2]], fine[:, [0, 2]], atol=1e-3)
    np.testing.assert_allclose(coarse[:, [1, 3]], fine[:, [1, 3]], atol=5e-2)


@settings(max_examples=200, deadline=None)
@given(
    phi=st.floats(-math.pi, math.pi),
    phi_dot=st.floats(-100.0, 100.0),
)
def test_the_bumper_never_pulls(phi: float, phi_dot: float) -> None:
    f = bumper_force(np.array(phi), np.array(phi_dot), SIM)
    assert f >= 0.0
    if bumper_compression(np.array(phi), SIM) <= 0.0:
        assert f == 0.0


def test_on_a_fast_rebound_the_force_is_zero_not_a_pull() -> None:
    p = SIM
    phi = p.phi_contact + 1e-3  # barely pressed in
    dl = float(bumper_compression(np.array(phi), p))
    # Leaving fast: the damper's term −c ΔL̇ exceeds the spring's k ΔL.
    phi_dot = -10.0 * p.k * dl / (p.c * p.h * math.sin(phi))
    assert p.k * dl + p.c * p.h * math.sin(phi) * phi_dot < 0.0
    assert bumper_force(np.array(phi), np.array(phi_dot), p) == 0.0
    # So the tilt's acceleration is gravity's alone, as if the bumper were not there.
    x = np.array([[phi, phi_dot, 0.0, 0.0]])
    free = accelerations(x, np.zeros((1, 1)), replace(p, bumper=False))
    np.testing.assert_allclose(accelerations(x, np.zeros((1, 1)), p), free)


def test_without_the_bumper_nothing_touches() -> None:
    p = replace(SIM, bumper=False)
    phi = np.linspace(-3.0, 3.0, 13)
    assert np.all(in_contact(phi, p) == 0.0)
    assert np.all(bumper_force(phi, np.ones_like(phi), p) == 0.0)


# -- the motors ----------------------------------------------------------------------------------


def test_positive_torque_pitches_the_body_forward_and_drives_the_wheels_back() -> None:
    acc = accelerations(np.zeros((1, 4)), np.array([[0.01]]), SIM)[0]
    assert acc[0] > 0.0
    assert acc[1] < 0.0
    # Closed form at φ = 0: [φ̈, ϑ̈] = M⁻¹ 2τ (1, −1).
    p = SIM
    m = np.array([[p.alpha, p.gamma], [p.gamma, p.beta]])
    np.testing.assert_allclose(acc, np.linalg.solve(m, [0.02, -0.02]))


def test_torque_is_clipped_to_the_motor_limit() -> None:
    x = np.array([[0.2, 1.0, 0.0, -3.0]])
    at_limit = step(x, np.array([[SIM.u_max]]), SIM)
    np.testing.assert_array_equal(step(x, np.array([[10.0]]), SIM), at_limit)
    np.testing.assert_array_equal(
        step(x, np.array([[-10.0]]), SIM), step(x, np.array([[-SIM.u_max]]), SIM)
    )


# -- batching and shapes -------------------------------------------------------------------------


def test_batched_step_equals_per_row_step() -> None:
    rng = np.random.default_rng(7)
    x = rng.normal(size=(9, 4)) * np.array([1.0, 3.0, 5.0, 10.0])
    u = rng.uniform(-0.06, 0.06, size=(9, 1))
    batched = step(x, u, SIM)
    for i in range(9):
        np.testing.assert_allclose(batched[i], step(x[i : i + 1], u[i : i + 1], SIM)[0])
        np.testing.assert_allclose(batched[i], step(x[i], u[i], SIM))


@settings(max_examples=40, deadline=None)
@given(
    states=hnp.arrays(
        np.float64,
        hnp.array_shapes(min_dims=1, max_dims=4, min_side=1, max_side=3).map(
            lambda s: (*s[:-1], 4)
        ),
        elements=st.floats(-2.0, 2.0),
    ),
    u=st.floats(-0.1, 0.1),
)
def test_step_round_trips_any_batch_shape(states: np.ndarray, u: float) -> None:
    action = np.full((*states.shape[:-1], 1), u)
    out = step(states, action, HW)
    assert out.shape == states.shape
    assert np.all(np.isfinite(out))
    flat = step(states.reshape(-1, 4), action.reshape(-1, 1), HW)
    np.testing.assert_allclose(out.reshape(-1, 4), flat)
    assert energy(states, HW).shape == states.shape[:-1]


def test_wrong_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match="state"):
        step(np.zeros((2, 3)), np.zeros((2, 1)), SIM)
    with pytest.raises(ValueError, match="action"):
        step(np.zeros((2, 4)), np.zeros((2,)), SIM)
    with pytest.raises(ValueError, match="action"):
        step(np.zeros((2, 4)), np.zeros((3, 1)), SIM)


def test_sin_cos_is_the_cosine_to_a_few_ulps_and_each_tilt_beyond_75_degrees_its_cosine() -> None:
    inside = np.linspace(-SQRT_COS_LIMIT, SQRT_COS_LIMIT, 2001)
    sin_phi, cos_phi = sin_cos(inside)
    np.testing.assert_array_equal(sin_phi, np.sin(inside))
    np.testing.assert_allclose(cos_phi, np.cos(inside), rtol=2e-15, atol=0)
    assert pytest.approx(math.radians(75.0)) == SQRT_COS_LIMIT
    # a tilt beyond 75° takes the cosine itself, and only that tilt: the others keep their own
    # values, the same as alone (a row's bits never depend on its batch)
    beyond = np.array([0.1, -2.0, 1.4])
    _, cos_beyond = sin_cos(beyond)
    assert cos_beyond[1] == np.cos(-2.0) and cos_beyond[1] < 0
    assert cos_beyond[2] == np.cos(1.4)
    for i, phi in enumerate(beyond):
        assert sin_cos(np.array([phi]))[1][0] == cos_beyond[i]
    # 0.1 rad takes the square root (here not the cosine's bits) beside a tilted row too
    assert cos_beyond[0] == math.sqrt(1.0 - math.sin(0.1) ** 2) != math.cos(0.1)
