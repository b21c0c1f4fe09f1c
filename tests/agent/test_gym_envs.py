"""The tasks as Gymnasium environments: API conformance and equality with the lab's model."""

from __future__ import annotations

import importlib.util
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from agent.tasks import registry
from agent.tasks.base import SimTask
from agent.tasks.gym_envs import GYM_IDS, TaskEnv, register_envs

SIM_IDS = {"ephe/Pendulum-v0": "pendulum", "ephe/CartPole-v0": "cartpole"}


def module_present(task_id: str) -> bool:
    module = registry._FACTORIES[task_id].partition(":")[0]
    return importlib.util.find_spec(module) is not None


@pytest.fixture(scope="module", autouse=True)
def registered() -> list[str]:
    return register_envs()


def test_register_envs_registers_every_registry_task_lazily(registered: list[str]) -> None:
    assert registered == list(GYM_IDS)
    assert set(GYM_IDS.values()) <= set(registry.TASK_IDS)
    for gym_id, task_id in GYM_IDS.items():
        spec = gym.spec(gym_id)
        assert spec.entry_point == "agent.tasks.gym_envs:TaskEnv"
        assert spec.vector_entry_point == "agent.tasks.gym_vector:TaskVectorEnv"
        assert spec.kwargs == {"task_id": task_id}
        # the length the model declares (balancer-hw and approach: 12,000 steps of 5 ms)
        assert spec.max_episode_steps == registry.get_task(task_id).max_steps
    assert register_envs() == registered  # calling it again is harmless


@pytest.mark.parametrize("gym_id", list(GYM_IDS))
def test_every_env_passes_gymnasiums_checker_without_a_warning(gym_id: str) -> None:
    env = gym.make(gym_id, render_mode="rgb_array").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a warning (an infinite bound, an odd range) fails
        check_env(env)
    env.close()


@pytest.mark.parametrize("gym_id", list(GYM_IDS))
def test_making_an_env_works_or_names_the_missing_task_module(gym_id: str) -> None:
    task_id = GYM_IDS[gym_id]
    if module_present(task_id):
        env = gym.make(gym_id)
        obs, _ = env.reset(seed=0)
        assert obs in env.observation_space
        env.close()
    else:
        with pytest.raises(gym.error.Error, match=rf"{task_id!r}.*agent\.tasks\."):
            gym.make(gym_id)


def test_a_task_whose_module_does_not_exist_fails_with_a_clear_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(registry._FACTORIES, "ghost", "agent.tasks.ghost_task:GhostTask")
    with pytest.raises(gym.error.Error, match=r"'ghost'.*agent\.tasks\.ghost_task"):
        TaskEnv("ghost")
    with pytest.raises(gym.error.Error, match="unknown task"):
        TaskEnv("no-such-task")


@pytest.mark.parametrize("task_id", list(SIM_IDS.values()))
def test_one_env_step_is_the_models_step(task_id: str) -> None:
    env = TaskEnv(task_id, normalize_actions=False)
    model = env.model
    seed = 5
    obs0, _ = env.reset(seed=seed)
    # the env draws the start, then the noise, from the generator seeded with `seed`
    rng = np.random.default_rng(seed)
    state0 = model.reset([rng], np.zeros(1, dtype=np.int64))
    noise = rng.standard_normal((model.max_steps + 1, model.n_noise))
    np.testing.assert_array_equal(env.state, state0[0])
    np.testing.assert_array_equal(obs0, model.observe(state0, noise[0:1])[0])

    action = 0.5 * model.action_high
    obs1, reward, terminated, truncated, _ = env.step(action)
    state1 = model.step(state0, action[None, :], noise[0:1])
    np.testing.assert_array_equal(env.state, state1[0])
    np.testing.assert_array_equal(obs1, model.observe(state1, noise[1:2])[0])
    assert reward == model.reward(state0, action[None, :], obs0[None, :])[0]
    assert terminated is bool(model.terminated(state1, obs0[None, :])[0])
    assert truncated is False


@pytest.mark.parametrize(("normalize", "limit"), [(True, 1.0), (False, 10.0)])
def test_actions_outside_the_box_saturate(normalize: bool, limit: float) -> None:
    a = TaskEnv("cartpole", normalize_actions=normalize)
    b = TaskEnv("cartpole", normalize_actions=normalize)
    a.reset(seed=1)
    b.reset(seed=1)
    obs_a, rew_a, *_ = a.step(np.array([100.0]))
    obs_b, rew_b, *_ = b.step(np.array([limit]))
    np.testing.assert_array_equal(obs_a, obs_b)
    assert rew_a == rew_b


@pytest.mark.parametrize("task_id", ["cartpole", "approach"])
def test_a_normalized_action_is_the_models_action_scaled_to_its_limits(task_id: str) -> None:
    normalized = TaskEnv(task_id)
    physical = TaskEnv(task_id, normalize_actions=False)
    high = physical.model.action_high
    assert normalized.action_space.low.tolist() == [-1.0] * high.size
    assert normalized.action_space.high.tolist() == [1.0] * high.size
    normalized.reset(seed=2)
    physical.reset(seed=2)
    for a in (0.3, -1.0, 0.75):
        got = normalized.step(np.full(high.size, a))
        want = physical.step(a * high)  # a symmetric range maps as u = high · a
        np.testing.assert_array_equal(got[0], want[0])
        assert got[1:4] == want[1:4]


@pytest.mark.parametrize("task_id", list(SIM_IDS.values()))
def test_observations_stay_in_their_bounds_to_the_terminal_one(task_id: str) -> None:
    env = TaskEnv(task_id)
    space = env.observation_space
    assert np.isfinite(space.high).all() and np.all(space.high < UNBOUNDED_OR_LESS)
    for episode in range(3):
        obs, _ = env.reset(seed=episode)
        done = False
        while not done:
            assert obs in space
            # full force along obs[1] (φ̇, ẋ): the pendulum is pumped until it spins past
            # 4π rad/s, the cart driven off its track
            push = 1.0 if obs[1] >= 0.0 else -1.0
            obs, _, terminated, truncated, _ = env.step(np.array([push]))
            done = terminated or truncated
        assert obs in space
        assert terminated, "the bound was never tested at a terminal state"


UNBOUNDED_OR_LESS = float(np.finfo(np.float32).max) * 1.0001


def test_frames_show_the_state() -> None:
    env = TaskEnv("cartpole", render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (400, 600, 3) and first.dtype == np.uint8
    for _ in range(10):
        env.step(np.array([1.0]))
    moved = env.render()
    assert not np.array_equal(first, moved)  # the cart has moved right
    # the cart's blue columns moved to the right
    blue = np.all(first == (60, 90, 160), axis=2).any(axis=0)
    blue_after = np.all(moved == (60, 90, 160), axis=2).any(axis=0)
    assert np.flatnonzero(blue_after).mean() > np.flatnonzero(blue).mean()
    with pytest.warns(UserWarning, match="render_mode"):
        assert TaskEnv("cartpole").render() is None  # no render_mode, no frame


def test_the_approach_frame_is_the_phones_camera_view() -> None:
    from agent.vision.render import RenderParams, render

    env = TaskEnv("approach", render_mode="rgb_array")
    env.reset(seed=4)
    state = env.state
    model = env.model
    fields = dict(
        zip(
            model.trajectory_fields,
            model.trajectory_row(state[None], np.zeros((1, 2)), np.zeros((1, 6)))[0],
            strict=True,
        )
    )
    bgr = render(
        fields["px"],
        fields["py"],
        fields["psi"],
        fields["phi"],
        camera=model.camera_params,
        target=model.target,
        rng=np.random.default_rng(0),
        width=320,
        look=RenderParams(noise_std=0.0),
    )
    np.testing.assert_array_equal(env.render(), bgr[..., ::-1])


@pytest.mark.parametrize("task_id", list(SIM_IDS.values()))
def test_an_env_episode_returns_what_the_lab_rollout_returns(task_id: str) -> None:
    env = TaskEnv(task_id, normalize_actions=False)
    task = env.task
    assert isinstance(task, SimTask)
    theta = np.asarray(task.defaults.eta0) + np.asarray(task.defaults.sigma0) * (
        np.random.default_rng(3).standard_normal(len(task.param_names))
    )
    seed = 17
    expected = task.evaluate_seeded(theta[None, :], np.array([seed]))
    obs, _ = env.reset(seed=seed)
    internal = task.policy.initial_internal(theta[None, :])
    total, steps = 0.0, 0
    while True:
        action, internal = task.policy.act(theta[None, :], obs[None, :], internal, task.dt)
        obs, reward, terminated, truncated, _ = env.step(action[0])
        total += float(reward)
        steps += 1
        if terminated or truncated:
            break
    assert steps == int(expected.steps[0])
    assert total == pytest.approx(float(expected.returns[0]), rel=1e-12, abs=1e-12)


def test_episodes_are_truncated_at_max_steps() -> None:
    env = TaskEnv("pendulum")
    env.reset(seed=0)
    zero = np.zeros(1)
    for t in range(env.model.max_steps):
        _, _, terminated, truncated, info = env.step(zero)
        assert not terminated  # no torque from rest never spins past 4π rad/s
        assert truncated is (t == env.model.max_steps - 1)
    assert info["t"] == env.model.max_steps
    with pytest.raises(gym.error.ResetNeeded):
        env.step(zero)


def test_reset_without_a_seed_continues_the_generator_and_counts_episodes() -> None:
    env = TaskEnv("cartpole")
    first, info0 = env.reset(seed=4)
    second, info1 = env.reset()
    again, info2 = env.reset(seed=4)
    assert not np.array_equal(first, second)
    np.testing.assert_array_equal(first, again)
    assert (info0["episode"], info1["episode"], info2["episode"]) == (0, 1, 0)
    _, info = env.reset(options={"episode": 7})
    assert info["episode"] == 7
