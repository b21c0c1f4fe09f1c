"""The vector env over the batched model: each sub-env is exactly a single env, autoreset as
Gymnasium 1.x's NEXT_STEP defines it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from agent.tasks.gym_envs import TaskEnv, register_envs
from agent.tasks.gym_vector import TaskVectorEnv


@pytest.fixture(scope="module", autouse=True)
def registered() -> list[str]:
    return register_envs()


def singles_run(
    gym_id: str, seeds: list[int], actions: np.ndarray, max_episode_steps: int | None = None
) -> tuple[np.ndarray, ...]:
    """What separate single envs answer to the same actions, reset by hand as NEXT_STEP does."""
    n_steps, n = actions.shape[:2]
    rew = np.zeros((n_steps, n))
    term, trunc = np.zeros((n_steps, n), bool), np.zeros((n_steps, n), bool)
    observations = []
    for i, seed in enumerate(seeds):
        env = gym.make(gym_id, max_episode_steps=max_episode_steps)
        o, _ = env.reset(seed=seed)
        column, restart = [o], False
        for t in range(n_steps):
            if restart:  # the step after an end starts the next episode, reward 0
                o, _ = env.reset()
                restart = False
            else:
                o, r, te, tr, _ = env.step(actions[t, i])
                rew[t, i], term[t, i], trunc[t, i] = r, te, tr
                restart = te or tr
            column.append(o)
        observations.append(column)
    return np.array(observations).transpose(1, 0, 2), rew, term, trunc


@pytest.mark.parametrize(
    ("gym_id", "limit"),
    [
        ("ephe/CartPole-v0", None),
        ("ephe/Pendulum-v0", 15),
    ],
)
def test_each_sub_env_is_a_single_env_with_next_step_autoreset(
    gym_id: str, limit: int | None
) -> None:
    n, n_steps, seed = 3, 120, 10
    vec = gym.make_vec(
        gym_id,
        num_envs=n,
        vectorization_mode="vector_entry_point",
        **({} if limit is None else {"max_episode_steps": limit}),
    )
    assert isinstance(vec.unwrapped, TaskVectorEnv)
    assert vec.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    actions = np.random.default_rng(1).uniform(-1, 1, size=(n_steps, n, 1))
    want_obs, want_rew, want_term, want_trunc = singles_run(
        gym_id, [seed + i for i in range(n)], actions, limit
    )
    obs, _ = vec.reset(seed=seed)
    np.testing.assert_array_equal(obs, want_obs[0])
    for t in range(n_steps):
        obs, rew, term, trunc, _ = vec.step(actions[t])
        np.testing.assert_array_equal(obs, want_obs[t + 1])
        np.testing.assert_array_equal(rew, want_rew[t])
        np.testing.assert_array_equal(term, want_term[t])
        np.testing.assert_array_equal(trunc, want_trunc[t])
    # the run saw episodes end, so autoreset was exercised
    assert (want_term | want_trunc).sum() >= n


@pytest.mark.parametrize("limit", [63, 64])
def test_an_autoreset_at_the_noise_buffers_end_draws_as_a_single_env(limit: int) -> None:
    """Truncated one step before the end of a sub-env's noise rows (CHUNK = 64) or at it: the
    step that resets it must not draw its next noise. The balancer draws noise (the pendulum
    does not) and lives through random actions; its observations show every draw exactly.
    Its reward sums in an order that depends on the batch (a last-bit difference, as before
    this test), so rewards are compared to 1e-12."""
    n, n_steps, seed = 3, 140, 10
    vec = gym.make_vec(
        "ephe/Balancer-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        max_episode_steps=limit,
    )
    actions = np.random.default_rng(1).uniform(-1, 1, size=(n_steps, n, 1))
    want_obs, want_rew, want_term, want_trunc = singles_run(
        "ephe/Balancer-v0", [seed + i for i in range(n)], actions, limit
    )
    obs, _ = vec.reset(seed=seed)
    for t in range(n_steps):
        obs, rew, term, trunc, _ = vec.step(actions[t])
        np.testing.assert_array_equal(obs, want_obs[t + 1])
        np.testing.assert_allclose(rew, want_rew[t], rtol=1e-12, atol=0)
        np.testing.assert_array_equal(term | trunc, want_term[t] | want_trunc[t])
    assert want_trunc.sum() >= 2 * n  # two ends each: the second episode ran past the refill


def test_spaces_are_the_single_envs_batched() -> None:
    vec = TaskVectorEnv("approach", 4)
    single = TaskEnv("approach")
    assert vec.single_action_space == single.action_space
    assert vec.single_observation_space == single.observation_space
    assert vec.action_space.shape == (4, 2)
    assert vec.observation_space.shape == (4, 6)
    obs, info = vec.reset(seed=0)
    assert obs in vec.observation_space
    assert info["episode"].tolist() == [0, 0, 0, 0]


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="num_envs"):
        TaskVectorEnv("cartpole", 0)
    with pytest.raises(ValueError, match="one seed per sub-env"):
        TaskVectorEnv("cartpole", 2).reset(seed=[1])
    with pytest.raises(RuntimeError, match="reset"):
        TaskVectorEnv("cartpole", 2).step(np.zeros((2, 1)))
