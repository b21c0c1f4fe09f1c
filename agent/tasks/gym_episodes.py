"""Episodes of a task's model stepped one control period at a time, for the Gymnasium envs.

:class:`Episodes` holds B episodes, each with its own generator, step count and episode
number, and steps any subset of them at once: the single env is B = 1, the vector env B =
``num_envs``. Each episode draws exactly as one row of :func:`~agent.tasks.base.rollout`
does: its start state, then all of its noise, from its own generator; so an episode's steps do
not depend on which others share the batch, and a policy gets the rollout's return.

Also here: the spaces both envs show. Actions are normalized, [-1, 1] per component mapped
affinely onto the model's [action_low, action_high] (a symmetric range maps as u = high · a,
exactly), or the model's own units with ``normalize_actions=False``; either way an action
outside the box is clipped to it, as the actuator saturates. Observations are bounded where
the model declares bounds (``observation_limits``), and by float32's largest value where it
has none (as Gymnasium's CartPole does), so that no bound is infinite.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from gymnasium import spaces

from agent.tasks.base import Array, BoolArray, EpisodeModel, IntArray

#: the bound of an observation component the model does not bound
UNBOUNDED = float(np.finfo(np.float32).max)


def observation_space(model: EpisodeModel, n_obs: int) -> spaces.Space[Array]:
    limits = getattr(model, "observation_limits", None)
    high = np.full(n_obs, UNBOUNDED) if limits is None else np.asarray(limits, dtype=np.float64)
    if high.shape != (n_obs,):
        raise ValueError(f"the model declares {high.size} observation limits for {n_obs} values")
    high = np.minimum(high, UNBOUNDED)
    return spaces.Box(-high, high, dtype=np.float64)


class ActionMap:
    """The env's action box and its map onto the model's action range."""

    def __init__(self, model: EpisodeModel, normalize: bool) -> None:
        self.low = np.asarray(model.action_low, dtype=np.float64)
        self.high = np.asarray(model.action_high, dtype=np.float64)
        self.normalize = normalize
        self.centre = 0.5 * (self.high + self.low)
        self.half_range = 0.5 * (self.high - self.low)
        ones = np.ones_like(self.low)
        self.space = (
            spaces.Box(-ones, ones, dtype=np.float64)
            if normalize
            else spaces.Box(self.low, self.high, dtype=np.float64)
        )

    def physical(self, action: Array) -> Array:
        """The model's action ``(B, n_action)`` for env actions ``(B, n_action)``, clipped."""
        if not self.normalize:
            return np.clip(action, self.low, self.high)
        return self.centre + self.half_range * np.clip(action, -1.0, 1.0)


#: steps of noise drawn at a time: an episode that ends early (most of a learner's first
#: ones) does not pay for drawing its whole length, and the draws are the same numbers in the
#: same order as rollout's up-front draw (a generator's normals do not depend on how many are
#: asked for at once)
CHUNK = 64


class Episodes:
    """B episodes of ``model``: state, noise, step and episode number of each.

    Each episode's noise is drawn from its generator ``CHUNK`` steps at a time as it runs;
    ``base`` is the step of each episode's first buffered row.
    """

    def __init__(self, model: EpisodeModel, n: int) -> None:
        self.model = model
        self.n = n
        self.rngs: list[np.random.Generator] = [np.random.default_rng() for _ in range(n)]
        self.episode = np.zeros(n, dtype=np.int64)  # the number the next reset gives each
        self.t = np.zeros(n, dtype=np.int64)
        self.base = np.zeros(n, dtype=np.int64)
        self.all = np.arange(n)
        # the observation's size is the model's; found from one start state
        probe = model.reset([np.random.default_rng(0)], np.zeros(1, dtype=np.int64))
        self.n_obs = int(model.observe(probe, np.zeros((1, model.n_noise))).shape[1])
        self.state: Array = np.zeros((n, probe.shape[1]))
        self.obs: Array = np.zeros((n, self.n_obs))
        self.noise: Array = np.zeros((n, CHUNK, model.n_noise))
        self.started = False
        #: steps after which an episode is truncated: the model's length, or fewer
        self.limit = model.max_steps

    def reset(self, rows: Sequence[int] | IntArray) -> None:
        """Start the next episode of each of ``rows`` from its generator, in rollout's order:
        the start state, then the noise."""
        idx = np.asarray(rows, dtype=np.int64)
        rngs = [self.rngs[int(i)] for i in idx]
        self.state[idx] = self.model.reset(rngs, self.episode[idx])
        for i, g in zip(idx, rngs, strict=True):
            g.standard_normal(out=self.noise[i])
        self.t[idx] = 0
        self.base[idx] = 0
        self.episode[idx] += 1
        self.obs[idx] = self.model.observe(self.state[idx], self.noise[idx, 0])
        self.started = True

    def step(self, action: Array, skip: BoolArray | None = None) -> tuple[Array, BoolArray]:
        """Step every episode with the model's ``action`` ``(B, n_action)``: their rewards and
        which terminated. As in rollout: the reward of acting in the old state on the old
        observation, with that step's noise; termination judged on the new state.

        The rows in ``skip`` (those the caller resets next) are stepped too, since one array
        operation over the whole batch costs what one over a part of it does and gathering
        the part costs more, but draw no noise: their generators stay where the reset
        expects them, and the reset overwrites everything else of theirs."""
        model = self.model
        k = self.t - self.base
        reward = model.reward(self.state, action, self.obs)
        state = model.step(self.state, action, self.noise[self.all, k])
        terminated = model.terminated(state, self.obs)
        t = self.t + 1
        k += 1
        full = k == CHUNK
        k[full] = 0
        for i in np.flatnonzero(full if skip is None else full & ~skip):
            # the next steps' noise, for those at the end of their rows
            self.rngs[i].standard_normal(out=self.noise[i])
            self.base[i] = t[i]
        self.state, self.t = state, t
        self.obs = model.observe(state, self.noise[self.all, k])
        return np.asarray(reward, dtype=np.float64), np.asarray(terminated, dtype=bool)

    def truncated(self, rows: IntArray | None = None) -> BoolArray:
        """Which of ``rows`` have run ``limit`` steps."""
        t = self.t if rows is None else self.t[rows]
        return np.asarray(t >= self.limit)
