"""The cart-pole task: one step against Gymnasium, equilibria, LQR balancing, stop rules."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

from agent.tasks import get_task
from agent.tasks.base import SimTask, rollout
from agent.tasks.cartpole import CartPoleModel, CartPoleParams, CartPolePolicy, step

P = CartPoleParams()


def cartpole_task() -> SimTask:
    task = get_task("cartpole")
    assert isinstance(task, SimTask)
    return task


def gymnasium_step(state: np.ndarray, force: float, params: CartPoleParams) -> np.ndarray:
    """One step of Gymnasium's CartPoleEnv set to the paper's constants and driven by ``force``."""
    from gymnasium.envs.classic_control import CartPoleEnv

    env = CartPoleEnv()
    env.gravity = params.g
    env.masscart = params.m_c
    env.masspole = params.m_p
    env.total_mass = params.m_c + params.m_p
    env.length = params.l
    env.polemass_length = params.m_p * params.l
    env.tau = params.dt
    env.kinematics_integrator = "euler"
    # Gymnasium pushes with ±force_mag: action 1 is +force_mag, action 0 is −force_mag
    env.force_mag = abs(force)
    env.state = np.array(state, dtype=np.float64)
    env.step(1 if force >= 0 else 0)
    return np.asarray(env.state, dtype=np.float64)


def linearized(params: CartPoleParams) -> tuple[np.ndarray, np.ndarray]:
    """ẋ = A x + B F about upright at rest, from Appendix A.2's equations (sin φ ≈ φ, cos φ ≈ 1)."""
    total, ml = params.total_mass, params.pole_moment
    den = 4.0 / 3.0 * params.l * total - ml
    a = np.zeros((4, 4))
    b = np.zeros((4, 1))
    a[0, 1] = a[2, 3] = 1.0
    a[3, 2] = params.g * total / den
    b[3, 0] = -1.0 / den
    a[1, 2] = -ml * a[3, 2] / total
    b[1, 0] = (1.0 - ml * b[3, 0]) / total
    return a, b


def lqr_theta(params: CartPoleParams) -> np.ndarray:
    """θ = −K of the continuous LQR with the reward's weights Q = I₄, R = 1."""
    a, b = linearized(params)
    p = scipy.linalg.solve_continuous_are(a, b, np.eye(4), np.eye(1))
    return -(b.T @ p).ravel()


def test_the_paper_constants() -> None:
    assert (P.m_c, P.m_p, P.l, P.g, P.f_max) == (1.0, 0.1, 0.5, 9.81, 10.0)
    assert (P.dt, P.max_steps, P.x_max, P.phi_max) == (0.02, 1000, 2.4, 0.7)
    assert (P.sd_x_dot, P.sd_phi_dot) == (0.01, 0.001)
    assert (P.x0_max, P.phi0_max) == (0.5, 0.2)


@pytest.mark.parametrize("seed", range(5))
def test_one_step_equals_gymnasium_with_the_same_constants(seed: int) -> None:
    rng = np.random.default_rng(seed)
    state = rng.uniform([-2, -2, -0.6, -3], [2, 2, 0.6, 3])
    force = float(rng.uniform(-10, 10))
    ours = step(state[None, :], np.array([[force]]), P)[0]
    np.testing.assert_allclose(ours, gymnasium_step(state, force, P), rtol=1e-13, atol=1e-15)


def test_the_step_is_batched_over_any_leading_shape() -> None:
    rng = np.random.default_rng(9)
    states = rng.normal(size=(3, 5, 4))
    forces = rng.uniform(-10, 10, (3, 5, 1))
    batched = step(states, forces, P)
    assert batched.shape == (3, 5, 4)
    np.testing.assert_allclose(batched[2, 4], step(states[2, 4], forces[2, 4], P))


def test_the_model_adds_the_papers_velocity_noise_only() -> None:
    model = CartPoleModel()
    state = np.array([[0.1, -0.2, 0.05, 0.3]])
    force = np.array([[1.5]])
    noise = np.array([[2.0, -3.0]])
    kick = model.step(state, force, noise) - step(state, force, P)
    np.testing.assert_allclose(kick, [[0.0, 2.0 * 0.01, 0.0, -3.0 * 0.001]], atol=1e-15)


def test_upright_at_rest_is_an_equilibrium_and_unstable() -> None:
    rest = np.zeros((1, 4))
    np.testing.assert_array_equal(step(rest, np.zeros((1, 1)), P), rest)
    # the step's Jacobian about upright is Euler's I + dt·A, and A has the fall's positive root
    eps = 1e-7
    jac = np.stack(
        [(step(eps * np.eye(4)[i : i + 1], np.zeros((1, 1)), P)[0]) / eps for i in range(4)],
        axis=1,
    )
    a, _ = linearized(P)
    np.testing.assert_allclose(jac, np.eye(4) + P.dt * a, rtol=1e-6, atol=1e-9)
    assert np.linalg.eigvals(a).real.max() > 3.0
    # a pole tilted by a milliradian falls with no force
    state = np.array([[0.0, 0.0, 1e-3, 0.0]])
    for _ in range(200):
        state = step(state, np.zeros((1, 1)), P)
    assert abs(state[0, 2]) > 0.7


def test_force_pushes_the_cart_and_tips_the_pole_back() -> None:
    nxt = step(np.zeros((1, 4)), np.array([[10.0]]), P)
    _, b = linearized(P)
    np.testing.assert_allclose(nxt[0, [1, 3]], P.dt * 10.0 * b[[1, 3], 0], rtol=1e-12)
    assert nxt[0, 1] > 0 > nxt[0, 3]


def test_force_is_theta_dot_x_clipped_to_ten_newtons() -> None:
    policy = CartPolePolicy()
    x = np.array([[0.1, 0.2, 0.03, -0.4], [1.0, 1.0, 0.5, 1.0], [1.0, 1.0, 0.5, 1.0]])
    theta = np.array([[1.0, 2.0, 30.0, 5.0], [10.0, 10.0, 10.0, 10.0], [-10.0, 0.0, 0.0, 0.0]])
    u, internal = policy.act(theta, x, policy.initial_internal(theta), P.dt)
    assert internal.shape == (3, 0)
    np.testing.assert_allclose(u[:, 0], [0.1 + 0.4 + 0.9 - 2.0, 10.0, -10.0])


def test_reward_is_eq8_with_identity_weights() -> None:
    model = CartPoleModel()
    state = np.array([[0.0, 0.0, 0.0, 0.0], [0.1, -0.2, 0.05, 0.3]])
    action = np.array([[0.0], [2.0]])
    expected = np.exp(-np.array([0.0, 0.01 + 0.04 + 0.0025 + 0.09 + 4.0]))
    np.testing.assert_allclose(model.reward(state, action, state), expected)


@pytest.mark.parametrize(
    ("state", "done"),
    [
        ([2.39, 0.0, 0.0, 0.0], False),
        ([2.4, 0.0, 0.0, 0.0], True),
        ([-2.4, 0.0, 0.0, 0.0], True),
        ([0.0, 0.0, 0.69, 0.0], False),
        ([0.0, 0.0, 0.7, 0.0], True),
        ([0.0, 0.0, -0.7, 0.0], True),
        ([0.0, 9.0, 0.0, 9.0], False),  # speeds do not end an episode
        ([0.01, 0.0, 0.01, 0.0], False),  # the target region does not end it either
    ],
)
def test_termination_rules(state: list[float], done: bool) -> None:
    s = np.array([state])
    assert bool(CartPoleModel().terminated(s, s)[0]) is done


def test_start_states_are_uniform_in_the_papers_box_at_rest() -> None:
    model = CartPoleModel()
    rngs = [np.random.default_rng(s) for s in range(300)]
    x0 = model.reset(rngs, np.zeros(300, dtype=np.int64))
    np.testing.assert_array_equal(x0[:, [1, 3]], 0.0)
    assert np.all(np.abs(x0[:, 0]) < 0.5) and np.abs(x0[:, 0]).max() > 0.45
    assert np.all(np.abs(x0[:, 2]) < 0.2) and np.abs(x0[:, 2]).max() > 0.18
    # exactly Generator.uniform's draws, x₀ then φ₀, each generator left after them: the start
    # states (and so every seeded run's returns) do not depend on how reset draws them
    again = [np.random.default_rng(s) for s in range(300)]
    want = [(g.uniform(-0.5, 0.5), g.uniform(-0.2, 0.2)) for g in again]
    np.testing.assert_array_equal(x0[:, [0, 2]], want)
    after = [g.standard_normal(3) for g in rngs]
    np.testing.assert_array_equal(after, [g.standard_normal(3) for g in again])


def test_the_lqr_gain_balances_for_the_full_episode_with_the_noise() -> None:
    task = cartpole_task()
    theta = lqr_theta(P)
    assert theta[2] > P.total_mass * P.g  # pushes the cart under the falling pole
    seeds = np.arange(20)
    res = task.evaluate_seeded(
        np.tile(theta, (20, 1)), seeds, trajectories=list(range(20)), decimate=1
    )
    np.testing.assert_array_equal(res.steps, P.max_steps)
    assert res.returns.min() > 700
    # every episode reaches the target region |x|, |φ| ≤ 0.05 and still runs on to 1000 steps
    for traj in res.trajectories:
        rows = np.array(traj.rows)
        in_target = (np.abs(rows[:, 0]) <= P.target_x) & (np.abs(rows[:, 2]) <= P.target_phi)
        assert in_target.any()
        assert len(rows) == P.max_steps
    # the noise acts: without it the same gain from the same start ends elsewhere
    quiet = CartPoleModel(replace(P, sd_x_dot=0.0, sd_phi_dot=0.0))
    alone = rollout(
        "cartpole", quiet, CartPolePolicy(), theta[None, :], seeds[:1], decimate=1, trajectories=[0]
    )
    assert alone.trajectories[0].rows[0] == res.trajectories[0].rows[0]
    assert alone.trajectories[0].rows[-1] != res.trajectories[0].rows[-1]


def test_no_force_lets_the_pole_fall_before_the_time_limit() -> None:
    task = cartpole_task()
    res = task.evaluate(np.zeros((20, 4)), np.random.default_rng(0), trajectories=[0], decimate=1)
    assert np.all(res.steps < 100)  # within two seconds
    last = np.array(res.trajectories[0].rows[-1])
    # it ended by the angle rule, one step after the last recorded state
    nxt = step(last[None, :4], np.zeros((1, 1)), P)
    assert abs(nxt[0, 2]) >= P.phi_max - 0.05


def test_the_task_has_the_paper_defaults() -> None:
    task = cartpole_task()
    d = task.defaults
    assert task.param_names == ("theta_x", "theta_x_dot", "theta_phi", "theta_phi_dot")
    assert d.eta0 == (0.0,) * 4
    assert d.sigma0_for("ephe-ab") == (35.0,) * 4 and d.sigma0_for("fem") == (35.0,) * 4
    assert d.sigma0_for("pgpe") == (5.0,) * 4 and d.sigma0_for("nes") == (5.0,) * 4
    assert d.n_per_iteration == 20
    assert d.method_options["pgpe"] == {"alpha_eta": 1e-4, "alpha_sigma": 1e-5}
    assert d.method_options["nes"] == {"alpha_eta": 1e-4, "alpha_sigma": 1e-5}
    assert d.method_options["fem"] == {"forgetting": 0.1}


def test_trajectory_rows_are_the_state_and_the_force() -> None:
    task = cartpole_task()
    theta = lqr_theta(P)[None, :]
    res = task.evaluate_seeded(theta, np.array([3]), trajectories=[0], decimate=1)
    traj = res.trajectories[0]
    assert traj.fields == ("x", "x_dot", "phi", "phi_dot", "u")
    rows = np.array(traj.rows)
    np.testing.assert_allclose(rows[:, 4], np.clip(rows[:, :4] @ theta[0], -10, 10), rtol=1e-12)
    g = np.random.default_rng(3)
    x0, phi0 = g.uniform(-0.5, 0.5), g.uniform(-0.2, 0.2)
    np.testing.assert_array_equal(rows[0, :4], [x0, 0.0, phi0, 0.0])
