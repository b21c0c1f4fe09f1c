"""A lab task's model as a ``gymnasium.vector.VectorEnv``: ``num_envs`` episodes in one batch.

The envs step together through the batched model (one array operation per equation for the
whole batch), which is what the lab's rollout does, so RL libraries use the tasks at batch
speed. Each sub-env is exactly a :class:`~agent.tasks.gym_envs.TaskEnv`: sub-env i reset with
``seed=s`` draws from a generator seeded ``s + i`` (as Gymnasium's ``SyncVectorEnv`` seeds its
envs), so its episodes equal a ``TaskEnv`` reset with ``seed=s + i`` and reset again without a
seed each time it ends. Autoreset is Gymnasium 1.x's default, ``AutoresetMode.NEXT_STEP``: the
step after a sub-env's episode ended starts its next episode, answers the new first
observation with reward 0 and neither flag, and ignores that sub-env's action.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from agent.tasks.base import Array, SimTask
from agent.tasks.gym_envs import load_task
from agent.tasks.gym_episodes import ActionMap, Episodes, observation_space


class TaskVectorEnv(VectorEnv[Array, Array, npt.NDArray[Any]]):
    """``num_envs`` episodes of a lab task's model in lockstep (see the module docstring)."""

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(
        self,
        task_id: str | None = None,
        num_envs: int = 1,
        *,
        task: SimTask | None = None,
        normalize_actions: bool = True,
        max_episode_steps: int | None = None,
    ) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        if task is None:
            if task_id is None:
                raise ValueError("TaskVectorEnv needs a task id or a task")
            task = load_task(task_id)
        self.task = task
        self.model = task.model
        self.num_envs = num_envs
        self._actions = ActionMap(self.model, normalize_actions)
        self._episodes = Episodes(self.model, num_envs)
        if max_episode_steps is not None:  # gymnasium.make_vec passes the spec's
            self._episodes.limit = min(self.model.max_steps, max_episode_steps)
        self.single_action_space = self._actions.space
        self.single_observation_space = observation_space(self.model, self._episodes.n_obs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._autoreset = np.zeros(num_envs, dtype=bool)

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Array, dict[str, Any]]:
        """Start every sub-env's episode; ``seed`` s seeds sub-env i with s + i (or one seed
        per sub-env as a list); ``options={"episode": k}`` numbers every first episode k."""
        episodes = self._episodes
        seeds = _seeds(seed, self.num_envs)
        for i, s in enumerate(seeds):
            if s is not None:
                episodes.rngs[i] = np.random.default_rng(s)
                episodes.episode[i] = 0
        if seed is None and not episodes.started:
            episodes.rngs = [np.random.default_rng() for _ in range(self.num_envs)]
        if options is not None and "episode" in options:
            episodes.episode[:] = int(options["episode"])
        numbers = episodes.episode.copy()
        episodes.reset(range(self.num_envs))
        self._autoreset[:] = False
        return episodes.obs.copy(), {"episode": numbers}

    def step(
        self, actions: Array
    ) -> tuple[Array, Array, npt.NDArray[Any], npt.NDArray[Any], dict[str, Any]]:
        episodes = self._episodes
        if not episodes.started:
            raise RuntimeError("call reset() before step()")
        act = self._actions.physical(
            np.asarray(actions, dtype=np.float64).reshape(self.num_envs, -1)
        )
        restart = self._autoreset
        if not restart.any():
            rewards, terminated = episodes.step(act)
        else:
            # the ended ones ignore their action: stepped with the rest, then reset to their
            # next episode, in the same generator
            rewards, terminated = episodes.step(act, skip=restart)
            rewards[restart], terminated[restart] = 0.0, False
            episodes.reset(np.flatnonzero(restart))
        truncated = episodes.truncated() & ~terminated
        truncated[restart] = False
        self._autoreset = terminated | truncated
        return episodes.obs.copy(), rewards, terminated, truncated, {"t": episodes.t.copy()}


def _seeds(seed: int | list[int | None] | None, n: int) -> list[int | None]:
    if seed is None:
        return [None] * n
    if isinstance(seed, int):
        return [seed + i for i in range(n)]
    if len(seed) != n:
        raise ValueError(f"need one seed per sub-env: {n} sub-envs, {len(seed)} seeds")
    return list(seed)
