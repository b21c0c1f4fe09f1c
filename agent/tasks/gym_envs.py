"""The lab's tasks as Gymnasium environments (the optional ``gymnasium`` extra).

:class:`TaskEnv` wraps a task's :class:`~agent.tasks.base.EpisodeModel` — the world without the
policy — as a ``gymnasium.Env``: the action is the model's action, normalized to [-1, 1] by
default or in the model's units with ``normalize_actions=False`` (clipped to its box either
way, as the actuator would saturate; :mod:`agent.tasks.gym_episodes`), the observation is the
model's observation in a Box bounded where the model has bounds, reward and termination are
the model's, and an episode is truncated after the model's ``max_steps`` steps (also the
spec's ``max_episode_steps``). ``render_mode="rgb_array"`` draws frames
(:mod:`agent.tasks.gym_render`); :class:`agent.tasks.gym_vector.TaskVectorEnv` is the vector
env over the batched model.

An episode runs exactly as one row of :func:`~agent.tasks.base.rollout` does: ``reset(seed=s)``
seeds the env's generator with ``s``, draws the initial state from it and then the episode's
noise, the same numbers in the same order as rollout (drawn as the episode runs), so the same
policy gets the same return here as from ``task.evaluate_seeded(θ, [s])`` (in the model's
units). ``reset()`` without a seed continues the generator.

Gymnasium 1.x no longer loads environments from package entry points, so the ids are made
known by calling :func:`register_envs` once::

    import gymnasium as gym
    from agent.tasks.gym_envs import register_envs

    register_envs()
    env = gym.make("ephe/CartPole-v0")
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from agent.tasks import registry
from agent.tasks.base import Array, EpisodeModel, SimTask
from agent.tasks.gym_episodes import ActionMap, Episodes, observation_space
from agent.tasks.gym_render import frame

#: Gymnasium id -> lab task id
GYM_IDS: dict[str, str] = {
    "ephe/Pendulum-v0": "pendulum",
    "ephe/CartPole-v0": "cartpole",
    "ephe/Balancer-v0": "balancer",
    "ephe/BalancerHW-v0": "balancer-hw",
    "ephe/Approach-v0": "approach",
}


def load_task(task_id: str) -> SimTask:
    """The lab task ``task_id``, or a clear error if its model is not part of this installation."""
    try:
        task = registry.get_task(task_id)
    except KeyError as e:
        raise gym.error.Error(str(e.args[0])) from None
    except ModuleNotFoundError as e:
        raise gym.error.Error(
            f"task {task_id!r} cannot be made: it needs the module {e.name}, which this "
            "installation of ephe-lab does not provide"
        ) from e
    if not isinstance(task, SimTask):
        raise gym.error.Error(f"task {task_id!r} is not a simulated task and has no model")
    return task


class TaskEnv(gym.Env[Array, Array]):
    """One episode at a time of a lab task's model (see the module docstring)."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 50}  # noqa: RUF012

    def __init__(
        self,
        task_id: str | None = None,
        *,
        task: SimTask | None = None,
        normalize_actions: bool = True,
        render_mode: str | None = None,
    ) -> None:
        if task is None:
            if task_id is None:
                raise ValueError("TaskEnv needs a task id or a task")
            task = load_task(task_id)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.task = task
        self.model: EpisodeModel = task.model
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.model.dt)}
        self._actions = ActionMap(self.model, normalize_actions)
        self.action_space = self._actions.space
        self._episodes = Episodes(self.model, 1)
        self.observation_space = observation_space(self.model, self._episodes.n_obs)
        self._last_action: Array = np.zeros((1, self._actions.low.size))

    @property
    def state(self) -> Array:
        """The model's state ``(n_state,)`` (a copy)."""
        if not self._episodes.started:
            raise gym.error.ResetNeeded("call reset() before reading the state")
        return np.array(self._episodes.state[0])

    @property
    def t(self) -> int:
        """Steps taken in this episode."""
        return int(self._episodes.t[0])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Array, dict[str, Any]]:
        """Start an episode; ``options={"episode": k}`` sets the episode number the model sees.

        Without it, episodes are numbered 0, 1, 2, ... from the last seeded reset (tasks such as
        the approach task change their start every few episodes).
        """
        super().reset(seed=seed)
        episodes = self._episodes
        episodes.rngs[0] = self.np_random
        if seed is not None:
            episodes.episode[0] = 0
        if options is not None and "episode" in options:
            episodes.episode[0] = int(options["episode"])
        number = int(episodes.episode[0])
        episodes.reset([0])
        self._last_action = np.zeros_like(self._last_action)
        return episodes.obs[0].copy(), {"episode": number}

    def step(self, action: Array) -> tuple[Array, SupportsFloat, bool, bool, dict[str, Any]]:
        episodes = self._episodes
        if not episodes.started:
            raise gym.error.ResetNeeded("call reset() before step()")
        if episodes.truncated()[0]:
            raise gym.error.ResetNeeded("the episode was truncated; call reset()")
        act = self._actions.physical(np.asarray(action, dtype=np.float64).reshape(1, -1))
        reward, terminated = episodes.step(act)
        self._last_action = act
        done = bool(terminated[0])
        truncated = bool(episodes.truncated()[0]) and not done
        return episodes.obs[0].copy(), float(reward[0]), done, truncated, {"t": self.t}

    def render(self) -> Any:  # gymnasium's signature: RenderFrame | list[RenderFrame] | None
        """The current frame as RGB ``(H, W, 3)`` uint8 (:mod:`agent.tasks.gym_render`)."""
        if self.render_mode is None:
            gym.logger.warn("render() without render_mode: make the env with render_mode=...")
            return None
        episodes = self._episodes
        if not episodes.started:
            raise gym.error.ResetNeeded("call reset() before render()")
        row = self.model.trajectory_row(episodes.state, self._last_action, episodes.obs)[0]
        return frame(self.model, row)


def register_envs() -> list[str]:
    """Register the ``ephe/...`` ids whose task the registry knows; returns the ids registered.

    Each spec carries the task's episode length as ``max_episode_steps`` (read from its model,
    where it is declared, so this builds each task once) and both entry points: the env,
    ``gym.make(id)``, and the vector env, ``gym.make_vec(id, n,
    vectorization_mode="vector_entry_point")``. A task whose module is not installed is
    still registered (without a length); making it raises :class:`gymnasium.error.Error`
    naming the module. Calling this again is harmless.
    """
    registered = []
    for gym_id, task_id in GYM_IDS.items():
        if task_id not in registry.TASK_IDS:
            continue
        if gym_id not in gym.registry:
            gym.register(
                id=gym_id,
                entry_point="agent.tasks.gym_envs:TaskEnv",
                vector_entry_point="agent.tasks.gym_vector:TaskVectorEnv",
                max_episode_steps=_episode_steps(task_id),
                kwargs={"task_id": task_id},
                disable_env_checker=False,
            )
        registered.append(gym_id)
    return registered


def _episode_steps(task_id: str) -> int | None:
    try:
        return load_task(task_id).max_steps
    except gym.error.Error:
        return None
