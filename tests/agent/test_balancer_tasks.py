"""The ``balancer`` and ``balancer-hw`` tasks: the task contract and the behaviours they promise."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from agent.tasks import get_task
from agent.tasks.balancer import (
    LQR_K_VARTHETA_DOT,
    BalancerModel,
    _from_hardware,
    default_params,
)
from agent.tasks.balancer_dynamics import accelerations, resting_state, step
from agent.tasks.balancer_hw import (
    COMMAND_FULL_SCALE,
    PAPER_THETA,
    BalancerHardwareModel,
    BalancerHardwarePolicy,
    command_torque,
    observation,
    upright_reward,
)
from agent.tasks.base import SimTask
from agent.tasks.robot import torque_per_command as hardware_torque_per_command
from agent.tasks.switching_controller import stabilizer

#: A hand-tuned θ for the simulation: the LQR stabilizer of LQR_K_VARTHETA_DOT's design, the
#: hardware's φ_s and a CPG at ω = −20 rad/s, which bounces the robot twice off its bumper.
HAND_THETA = np.array([0.1384, 0.01195, 0.0, 0.00214, math.radians(20.0), -20.0, 0.0])


def sim_task(steps: int | None = None) -> SimTask:
    task = get_task("balancer")
    assert isinstance(task, SimTask)
    if steps is None:
        return task
    return replace(task, model=replace(BalancerModel(), episode_steps=steps))


def hw_task(steps: int | None = None) -> SimTask:
    task = get_task("balancer-hw")
    assert isinstance(task, SimTask)
    if steps is None:
        return task
    return replace(task, model=replace(BalancerHardwareModel(), episode_steps=steps))


def upright_from(rows: np.ndarray) -> int | None:
    """Index of the first row from which |φ| stays within 5° to the end, if any."""
    outside = np.flatnonzero(np.abs(rows[:, 0]) > math.radians(5.0))
    if len(outside) == 0:
        return 0
    return None if outside[-1] == len(rows) - 1 else int(outside[-1] + 1)


# -- the contract ---------------------------------------------------------------------------------


def test_registry_builds_both_tasks_with_the_paper_parameters() -> None:
    sim, hw = sim_task(), hw_task()
    assert sim.id == "balancer"
    assert sim.param_names == (
        "k_phi", "k_phi_dot", "k_vartheta", "k_vartheta_dot", "phi_s", "omega", "beta",
    )  # fmt: skip
    assert sim.dt == 0.02
    assert sim.model.max_steps == 1000
    assert hw.id == "balancer-hw"
    assert hw.param_names == ("k_phi", "k_phi_dot", "k_vartheta_dot", "omega", "beta")
    assert hw.dt == 0.005
    assert hw.model.max_steps == 12_000
    d = hw.defaults
    assert d.eta0 == (0.0,) * 5
    assert d.sigma0 == d.sigma0_gradient == (100.0, 200.0, 20.0, 20.0, 20.0)
    assert (d.n_per_iteration, d.max_iterations) == (10, 10)
    assert d.method_options["pgpe"] == {"alpha_eta": 5e-6, "alpha_sigma": 3e-5}
    s = sim.defaults
    assert len(s.eta0) == len(s.sigma0) == len(s.sigma0_gradient) == 7
    assert s.n_per_iteration == 20
    assert s.method_options["fem"] == {"forgetting": 0.2}
    assert all(g < e for g, e in zip(s.sigma0_gradient, s.sigma0, strict=True))
    body = sim.defaults.experiment_body("pgpe")
    assert body["sigma0"] == list(s.sigma0_gradient)


@pytest.mark.parametrize("make", [sim_task, lambda: hw_task(steps=200)])
def test_wrong_theta_length_is_refused(make: object) -> None:
    task = make()  # type: ignore[operator]
    n = len(task.param_names)
    for bad in (np.zeros((2, n - 1)), np.zeros((2, n + 1)), np.zeros((2, n, 1))):
        with pytest.raises(ValueError, match="takes θ of length"):
            task.evaluate(bad, np.random.default_rng(0))


def test_sim_is_deterministic_and_batch_equals_single() -> None:
    task = sim_task(steps=150)  # 3 s: the standing-up phase, where the rows differ most
    rng = np.random.default_rng(4)
    prior = np.asarray(task.defaults.eta0) + np.asarray(task.defaults.sigma0) * (
        rng.standard_normal((3, 7))
    )
    thetas = np.vstack([HAND_THETA, task.defaults.eta0, np.zeros(7), prior])
    a = task.evaluate(thetas[:3], np.random.default_rng(11))
    b = task.evaluate(thetas[:3], np.random.default_rng(11))
    np.testing.assert_array_equal(a.returns, b.returns)
    seeds = np.arange(5, 11)
    batch = task.evaluate_seeded(thetas, seeds)
    for i in range(len(seeds)):
        single = task.evaluate_seeded(thetas[i : i + 1], seeds[i : i + 1])
        assert single.returns[0] == batch.returns[i], f"row {i}"
    assert np.all((batch.returns >= 0.0) & (batch.returns <= task.model.max_steps))
    assert np.all(batch.steps == task.model.max_steps)  # the bumper keeps it from falling over


def test_reward_of_a_row_is_the_same_in_any_batch() -> None:
    """Eq. 8's cost per row in its own arithmetic: a batch's size or layout never changes a bit."""
    model = BalancerModel()
    rng = np.random.default_rng(9)
    for size in range(1, 25):
        state = rng.standard_normal((size, 4))
        action = 0.05 * rng.standard_normal((size, 1))
        together = model.reward(state, action, state)
        for i in range(size):
            row = slice(i, i + 1)
            alone = model.reward(state[row].copy(), action[row].copy(), state[row].copy())
            assert alone[0] == together[i], f"row {i} of {size}"
    x = np.array([[0.1, -0.2, 3.0, 0.4]])
    u = np.array([[0.03]])
    cost = 0.1**2 + 0.2**2 + 0.4**2 + 0.03**2  # Q = diag(1, 1, 0, 1), R = 1: ϑ not weighed
    assert model.reward(x, u, x)[0] == pytest.approx(math.exp(-cost), rel=1e-15)


def test_hw_is_deterministic_and_batch_equals_single() -> None:
    task = hw_task(steps=400)
    thetas = np.array([PAPER_THETA, np.zeros(5), [300.0, 800.0, -5.0, 10.0, 0.0]])
    a = task.evaluate(thetas, np.random.default_rng(3))
    b = task.evaluate(thetas, np.random.default_rng(3))
    np.testing.assert_array_equal(a.returns, b.returns)
    seeds = np.array([1, 2, 3])
    batch = task.evaluate_seeded(thetas, seeds)
    for i in range(3):
        single = task.evaluate_seeded(thetas[i : i + 1], seeds[i : i + 1])
        assert single.returns[0] == batch.returns[i]
    assert np.all((batch.returns >= 0.0) & (batch.returns <= 400))
    assert np.all(batch.returns == np.round(batch.returns))  # binary rewards


def test_trajectory_fields_and_rows() -> None:
    task = sim_task()
    out = task.evaluate_seeded(HAND_THETA[None], np.array([0]), trajectories=[0], decimate=5)
    (traj,) = out.trajectories
    assert traj.fields == ("phi", "phi_dot", "vartheta", "vartheta_dot", "u", "bumper")
    rows = np.array(traj.rows)
    assert rows.shape == (200, 6)
    assert rows[0, 0] == pytest.approx(math.radians(60.0))  # starts resting at 60°
    assert rows[0, 5] == 1.0  # on its bumper
    assert np.all(np.isin(rows[:, 5], [0.0, 1.0]))
    assert traj.meta["return"] == pytest.approx(out.returns[0])


# -- the simulation task -------------------------------------------------------------------------


def test_hand_tuned_theta_bounces_up_and_balances() -> None:
    task = sim_task()
    out = task.evaluate_seeded(
        np.tile(HAND_THETA, (3, 1)), np.array([0, 1, 2]), trajectories=[0, 1, 2], decimate=1
    )
    assert np.all(out.returns > 600.0)  # of 1000
    for traj in out.trajectories:
        rows = np.array(traj.rows)
        start = upright_from(rows)
        assert start is not None and start * task.dt < 2.0  # up within 2 s, then stays up
        bumper = rows[:, 5]
        assert np.count_nonzero((bumper[1:] == 1.0) & (bumper[:-1] == 0.0)) >= 1  # it bounced
        assert np.all(bumper[start:] == 0.0)
        # Balanced means still, too: the wheels come to rest.
        assert np.max(np.abs(rows[-250:, 3])) < 5.0


def test_eta0_stands_up_and_its_stabilizer_balances() -> None:
    task = sim_task()
    eta0 = np.array(task.defaults.eta0)
    out = task.evaluate_seeded(eta0[None], np.array([4]), trajectories=[0], decimate=1)
    assert out.returns[0] > 400.0
    assert upright_from(np.array(out.trajectories[0].rows)) is not None
    # Its stabilizer alone (φ_s beyond reach), from 10°: stays within 5° and stops the wheels.
    model = BalancerModel()
    x = np.array([[math.radians(10.0), 0.0, 0.0, 0.0]])
    for _ in range(500):
        x = model.step(x, np.clip(-x @ eta0[:4, None], -0.05, 0.05), np.zeros((1, 4)))
    assert abs(x[0, 0]) < math.radians(1.0)
    assert abs(x[0, 3]) < 1.0


def test_samples_of_the_prior_spread_their_returns() -> None:
    task = sim_task()
    d = task.defaults
    rng = np.random.default_rng(2024)
    thetas = np.array(d.eta0) + np.array(d.sigma0) * rng.standard_normal((40, 7))
    returns = task.evaluate(thetas, rng).returns
    # Some samples stand the robot up and earn hundreds, others only rock it on the bumper.
    assert np.count_nonzero(returns > 300.0) >= 5
    assert np.count_nonzero(returns < 50.0) >= 5
    assert returns.max() > 10 * np.median(returns)


def test_lqr_wheel_gain_is_the_discrete_lqr_of_the_linearized_robot() -> None:
    linalg = pytest.importorskip("scipy.linalg")
    p = default_params()

    def f(x: np.ndarray, u: float) -> np.ndarray:
        acc = accelerations(x[None], np.array([[u]]), p)[0]
        return np.array([x[1], acc[0], x[3], acc[1]])

    eps = 1e-7
    a = np.column_stack([(f(eps * e, 0.0) - f(-eps * e, 0.0)) / (2 * eps) for e in np.eye(4)])
    b = (f(np.zeros(4), eps) - f(np.zeros(4), -eps)) / (2 * eps)
    m = np.zeros((5, 5))
    m[:4, :4], m[:4, 4] = a, b
    e = linalg.expm(m * p.dt)  # zero-order hold over the control period
    keep = [0, 1, 3]  # the reward weighs φ, φ̇, ϑ̇ (not ϑ)
    ad, bd = e[np.ix_(keep, keep)], e[keep, 4:5]
    pm = linalg.solve_discrete_are(ad, bd, np.eye(3), np.eye(1))
    k = np.linalg.solve(np.eye(1) + bd.T @ pm @ bd, bd.T @ pm @ ad)[0]
    assert k[2] == pytest.approx(LQR_K_VARTHETA_DOT, rel=5e-3)
    np.testing.assert_allclose(k, HAND_THETA[[0, 1, 3]], rtol=5e-3)


def test_hardware_gains_convert_to_the_same_torque() -> None:
    rng = np.random.default_rng(1)
    p = default_params()
    states = rng.normal(size=(20, 4)) * np.array([0.3, 2.0, 5.0, 10.0])
    hw_obs = observation(states, np.zeros((20, 4)), 0.0)
    k_phi, k_phi_dot, k_w, _, _ = PAPER_THETA
    hw_u = stabilizer(np.tile([k_phi, k_phi_dot, k_w, k_w], (20, 1)), hw_obs)
    sim_k = _from_hardware(*PAPER_THETA)
    sim_gains = np.tile([sim_k[0], sim_k[1], 0.0, sim_k[2]], (20, 1))
    np.testing.assert_allclose(stabilizer(sim_gains, states), command_torque(hw_u, p))
    assert hardware_torque_per_command() == pytest.approx(p.u_max / COMMAND_FULL_SCALE)


# -- the hardware protocol -------------------------------------------------------------------------


def test_observation_is_in_the_robots_units() -> None:
    state = np.array([[math.radians(12.0), 1.5, 0.0, 4.0]])
    obs = observation(state, np.zeros((1, 4)), 0.01)
    # φ in degrees, φ̇ in rad/s, the encoders' −(ϑ̇ − φ̇) in rad/s on both wheels.
    np.testing.assert_allclose(obs[0], [12.0, 1.5, -2.5, -2.5])
    noisy = observation(state, np.array([[1.0, 0.0, 1.0, -1.0]]), 0.01)
    np.testing.assert_allclose(noisy[0], [12.0 + math.degrees(0.01), 1.5, -2.49, -2.51])


def test_upright_reward_region() -> None:
    phi = np.array([0.0, 5.0, -5.0, 5.01, 0.0, 0.0, 0.0])
    phi_dot = np.array([0.0, 0.0, 0.0, 0.0, math.radians(173.0), -math.radians(173.0), 3.1])
    np.testing.assert_array_equal(upright_reward(phi, phi_dot), [1, 1, 1, 0, 1, 1, 0])


def test_command_full_scale_is_the_stall_torque() -> None:
    p = replace(BalancerHardwareModel().params)
    assert command_torque(np.array(COMMAND_FULL_SCALE), p) == pytest.approx(p.u_max)
    x = np.zeros((1, 4))
    full = step(x, command_torque(np.array([[COMMAND_FULL_SCALE]]), p), p)
    beyond = step(x, command_torque(np.array([[3 * COMMAND_FULL_SCALE]]), p), p)
    np.testing.assert_array_equal(full, beyond)


def test_hw_policy_uses_one_wheel_gain_and_the_fixed_threshold() -> None:
    policy = BalancerHardwarePolicy()
    theta = np.array([PAPER_THETA])
    cpg = policy.initial_internal(theta)
    inside = np.array([[3.0, 0.2, 1.0, -2.0]])
    u, _ = policy.act(theta, inside, cpg, 0.005)
    k_phi, k_phi_dot, k_w, _, _ = PAPER_THETA
    assert u[0, 0] == pytest.approx(-(k_phi * 3.0 + k_phi_dot * 0.2 + k_w * (1.0 - 2.0)))
    swapped, _ = policy.act(theta, inside[:, [0, 1, 3, 2]], cpg, 0.005)
    assert swapped[0, 0] == pytest.approx(u[0, 0])
    outside = np.array([[20.5, 0.2, 1.0, -2.0]])  # beyond φ_s = 20°: the CPG's output, 0 at t=0
    u_out, _ = policy.act(theta, outside, cpg, 0.005)
    assert u_out[0, 0] == 0.0


def test_zero_theta_rests_on_the_bumper_and_earns_nothing() -> None:
    task = hw_task(steps=400)
    out = task.evaluate_seeded(np.zeros((1, 5)), np.array([0]), trajectories=[0], decimate=10)
    assert out.returns[0] == 0.0
    rows = np.array(out.trajectories[0].rows)
    np.testing.assert_allclose(rows[:, 0], math.radians(25.0), atol=1e-9)
    assert np.all(rows[:, 5] == 1.0)
    model = task.model
    assert isinstance(model, BalancerHardwareModel)
    np.testing.assert_array_equal(resting_state(model.params), [math.radians(25.0), 0, 0, 0])


@pytest.mark.slow
def test_the_papers_learned_theta_stands_up_and_balances_for_the_minute() -> None:
    task = hw_task()
    out = task.evaluate_seeded(
        np.tile(PAPER_THETA, (2, 1)), np.array([0, 1]), trajectories=[0, 1], decimate=10
    )
    assert np.all(out.returns >= 0.95 * 12_000)
    for traj in out.trajectories:
        rows = np.array(traj.rows)
        start = upright_from(rows)
        assert start is not None and traj.t[start] < 4.0  # the paper: "after 4 s"
        assert np.all(rows[start:, 5] == 0.0)  # off the bumper for good


@pytest.mark.slow
def test_hw_prior_samples_spread_their_returns() -> None:
    task = hw_task()
    d = task.defaults
    rng = np.random.default_rng(7)
    thetas = np.array(d.eta0) + np.array(d.sigma0) * rng.standard_normal((20, 5))
    returns = task.evaluate(thetas, rng).returns
    # The CPG kicks some samples upright for a while, most never leave the bumper.
    assert np.count_nonzero(returns == 0.0) >= 5
    assert np.count_nonzero(returns > 100.0) >= 3
    assert returns.max() > 500.0


def test_the_declared_prior_is_the_hardware_theta_in_this_tasks_units() -> None:
    """ephe.contract writes η₀ and σ₀ out as data; they are the conversion of the paper's
    hardware θ and σ₀ through this robot's motor constant (docs/balancer-model.md)."""
    from agent.tasks.balancer import prior

    eta0, sigma0 = prior()
    d = sim_task().defaults
    assert d.eta0 == eta0 and d.sigma0 == sigma0
    assert d.sigma0_gradient == tuple(s * 5.0 / 35.0 for s in sigma0)
