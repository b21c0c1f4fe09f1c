"""What every task provides: the contract the sim worker, the bench and the tests rely on.

A task is a pure model. Its physics is a batched ``step(state, action, params)`` over arrays
shaped ``(*batch, n)``, its parameters a frozen dataclass named as in the paper. A task pairs an
:class:`EpisodeModel` (initial states, noisy transition, observation, reward, termination) with a
:class:`Policy` (θ and an observation to an action, with any internal state such as the CPG of
Eq. 9), and :func:`rollout` runs a whole batch of θ through them in one vectorized loop.

Randomness: each episode draws its initial state and all of its noise from its own generator,
seeded from the caller's generator. So the same caller's state gives the same returns, and an
episode's return does not depend on which other episodes share its batch.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from ephe.contract import Geometry, TaskDefaults, TrajectoryJSON

Array = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True)
class Trajectory:
    """A decimated episode, JSON-ready for the server and the dashboard's replay.

    ``fields`` names the columns of ``rows``; ``t`` holds each row's time in seconds. Field
    names are shared across tasks so the dashboard can pose a model from them: ``phi`` (tilt or
    pole angle, rad, 0 = upright), ``phi_dot`` (rad/s), ``x`` (cart position, m), ``vartheta``
    (wheel angle, rad), ``px``, ``py`` (planar position, m), ``psi`` (heading, rad), ``u`` (the
    command), ``bumper`` (1 while the bumper touches the floor), ``c_x``, ``D`` (camera).
    """

    task: str
    dt: float
    fields: tuple[str, ...]
    t: tuple[float, ...]
    rows: tuple[tuple[float, ...], ...]
    meta: Mapping[str, Any] = field(default_factory=dict)
    #: the model's dimensions, so the dashboard poses the right model (ephe.contract.Geometry)
    geometry: Geometry | None = None

    def to_json(self) -> TrajectoryJSON:
        out: TrajectoryJSON = {
            "task": self.task,
            "dt": self.dt,
            "fields": list(self.fields),
            "t": list(self.t),
            "rows": [list(r) for r in self.rows],
            "meta": dict(self.meta),
        }
        if self.geometry is not None:
            out["geometry"] = self.geometry
        return out


@dataclass(frozen=True)
class Rollout:
    """The outcome of :meth:`SimTask.evaluate` for a batch of B parameter vectors."""

    returns: Array  # (B,) R(h) of each episode
    steps: IntArray  # (B,) number of steps run before termination or the time limit
    trajectories: tuple[Trajectory, ...] = ()  # one per requested row, in request order


class EpisodeModel(Protocol):
    """A task's world: everything but the policy. Pure: all noise is passed in.

    ``noise`` arguments are the standard normal draws of one step, shaped ``(B, n_noise)``;
    the model decides which columns drive the process and which the observation.
    """

    @property
    def dt(self) -> float: ...

    @property
    def max_steps(self) -> int: ...

    @property
    def n_noise(self) -> int: ...

    @property
    def action_low(self) -> Array: ...

    @property
    def action_high(self) -> Array: ...

    @property
    def trajectory_fields(self) -> tuple[str, ...]: ...

    @property
    def geometry(self) -> Geometry: ...

    def reset(self, rngs: Sequence[np.random.Generator], episodes: IntArray) -> Array:
        """Initial states ``(B, n_state)``, episode b drawn from ``rngs[b]`` only."""
        ...

    def observe(self, state: Array, noise: Array) -> Array:
        """What the controller sees ``(B, n_obs)``."""
        ...

    def step(self, state: Array, action: Array, noise: Array) -> Array:
        """The next state after one control period with ``action`` held."""
        ...

    def reward(self, state: Array, action: Array, obs: Array) -> Array:
        """The immediate reward ``r_t`` ``(B,)`` of acting ``action`` in ``state``."""
        ...

    def terminated(self, state: Array, obs: Array) -> BoolArray:
        """Which episodes end at ``state`` ``(B,)``."""
        ...

    def trajectory_row(self, state: Array, action: Array, obs: Array) -> Array:
        """Columns ``trajectory_fields`` for every episode ``(B, len(fields))``."""
        ...


@runtime_checkable
class DescribesEpisodes(Protocol):
    """An :class:`EpisodeModel` that tells each recorded episode's set-up in its ``meta``.

    Optional: :func:`rollout` asks models that have it (the approach task names its start
    position and target) and merges the answer under ``"return"`` and ``"steps"``.
    """

    def episode_meta(self, initial: Array, episodes: IntArray) -> list[dict[str, Any]]:
        """JSON-ready facts per episode from its initial state ``(B, n_state)``."""
        ...


@runtime_checkable
class HasStartSchedule(Protocol):
    """An :class:`EpisodeModel` whose start depends on the episode number (the approach task's
    X1–X4): multi-start evaluation runs a θ's j-th episode from schedule entry j mod n_starts."""

    def start_episode(self, j: IntArray) -> IntArray:
        """Episode numbers whose starts are the schedule's entries ``j mod n_starts``."""
        ...


class Policy(Protocol):
    """θ and an observation to an action; ``internal`` carries controller state (the CPG)."""

    @property
    def n_internal(self) -> int: ...

    def initial_internal(self, thetas: Array) -> Array:
        """``(B, n_internal)`` internal state at the episode's start."""
        ...

    def act(self, thetas: Array, obs: Array, internal: Array, dt: float) -> tuple[Array, Array]:
        """``(action (B, n_action), next internal (B, n_internal))``."""
        ...


def episode_rngs(seeds: IntArray) -> list[np.random.Generator]:
    return [np.random.default_rng(int(s)) for s in seeds]


def rollout(
    task_id: str,
    model: EpisodeModel,
    policy: Policy,
    thetas: Array,
    seeds: IntArray,
    *,
    episodes: IntArray | None = None,
    trajectories: Sequence[int] = (),
    decimate: int = 5,
    max_steps: int | None = None,
) -> Rollout:
    """Run one episode per row of ``thetas`` with per-episode seeds, all rows in lockstep.

    At step t the controller sees o_t = observe(x_t), acts u_t, collects r_t = reward(x_t, u_t,
    o_t), and the world moves to x_{t+1}; an episode stops collecting reward once
    terminated(x_{t+1}) holds (the paper's stop conditions), and the loop ends when all have.
    """
    batch = thetas.shape[0]
    episodes = _checked_episodes(batch, seeds, episodes, decimate)
    n_steps = model.max_steps if max_steps is None else max_steps
    rngs = episode_rngs(seeds)
    state = model.reset(rngs, episodes)
    noise = _episode_noise(rngs, n_steps, model.n_noise)
    internal = policy.initial_internal(thetas)
    alive = np.ones(batch, dtype=bool)
    returns = np.zeros(batch)
    steps = np.zeros(batch, dtype=np.int64)
    recorded = [int(i) for i in trajectories]
    described: list[dict[str, Any]] = [{} for _ in recorded]
    if recorded and isinstance(model, DescribesEpisodes):
        described = model.episode_meta(state[recorded], episodes[recorded])
    times: list[float] = []
    rows: list[Array] = []
    dt = model.dt
    n_alive = batch
    t = -1
    for t in range(n_steps):
        noise_t = noise[:, t]
        obs = model.observe(state, noise_t)
        action, internal = policy.act(thetas, obs, internal, dt)
        reward = model.reward(state, action, obs)
        # the mask costs a pass of its own: skipped while every episode runs
        np.add(returns, reward, out=returns, where=alive if n_alive < batch else True)
        if recorded and t % decimate == 0:
            times.append(t * dt)
            rows.append(model.trajectory_row(state, action, obs)[recorded])
        state = model.step(state, action, noise_t)
        # an episode's step count is written once, when it ends (t + 1 rewards collected)
        ended = alive & model.terminated(state, obs)
        if np.count_nonzero(ended):
            steps[ended] = t + 1
            alive &= ~ended
            n_alive = int(np.count_nonzero(alive))
            if not n_alive:
                break
    steps[alive] = t + 1  # the episodes the time limit ended
    trajs = _recorded(task_id, model, decimate, recorded, times, rows, described, returns, steps)
    return Rollout(returns=returns, steps=steps, trajectories=trajs)


def _recorded(
    task_id: str,
    model: EpisodeModel,
    decimate: int,
    recorded: Sequence[int],
    times: Sequence[float],
    rows: Sequence[Array],
    described: Sequence[Mapping[str, Any]],
    returns: Array,
    steps: IntArray,
) -> tuple[Trajectory, ...]:
    """The recorded episodes' trajectories, in request order."""
    if not recorded:
        return ()
    stacked = np.stack(rows, axis=1) if rows else np.zeros((len(recorded), 0, 0))
    return tuple(
        _trajectory(task_id, model, decimate, times, stacked[k], described[k], returns[i], steps[i])
        for k, i in enumerate(recorded)
    )


def _checked_episodes(
    batch: int, seeds: IntArray, episodes: IntArray | None, decimate: int
) -> IntArray:
    """The episode numbers (default 0), after checking the arguments fit the batch."""
    if seeds.shape != (batch,):
        raise ValueError(f"need one seed per θ row: {batch} rows, seeds of shape {seeds.shape}")
    episodes = np.zeros(batch, dtype=np.int64) if episodes is None else episodes
    if episodes.shape != (batch,):
        raise ValueError(f"need one episode number per θ row, got shape {episodes.shape}")
    if decimate < 1:
        raise ValueError("decimate must be at least 1")
    return episodes


def _episode_noise(rngs: Sequence[np.random.Generator], n_steps: int, n_noise: int) -> Array:
    """All of an episode's noise, drawn up front from its own generator, so the draws do not
    depend on the batch it runs in. Episode-major, (B, T, n_noise), each episode's draws
    written in place (stacking them along the middle axis would copy element by element, at a
    few µs per step of a batch of 400); step t reads the (B, n_noise) view noise[:, t]."""
    noise = np.empty((len(rngs), n_steps, n_noise))
    for b, g in enumerate(rngs):
        g.standard_normal(out=noise[b])
    return noise


def _trajectory(
    task_id: str,
    model: EpisodeModel,
    decimate: int,
    times: Sequence[float],
    rows: Array,
    described: Mapping[str, Any],
    ret: float,
    steps: int,
) -> Trajectory:
    """One recorded episode: its rows up to its last step, its return and set-up."""
    steps = int(steps)
    kept = int(np.ceil(steps / decimate))
    return Trajectory(
        task=task_id,
        dt=model.dt * decimate,
        fields=model.trajectory_fields,
        t=tuple(times[:kept]),
        rows=tuple(tuple(float(v) for v in row) for row in rows[:kept]),
        meta={**described, "return": float(ret), "steps": steps},
        geometry=model.geometry,
    )


@dataclass(frozen=True)
class SimTask:
    """A task assembled from its model, policy and the paper's settings."""

    defaults: TaskDefaults  # the paper's settings, with the task's id and θ's names
    model: EpisodeModel
    policy: Policy

    @property
    def id(self) -> str:
        return self.defaults.task

    @property
    def param_names(self) -> tuple[str, ...]:
        return self.defaults.param_names

    @property
    def dt(self) -> float:
        return self.model.dt

    @property
    def max_steps(self) -> int:
        return self.model.max_steps

    def evaluate(
        self,
        thetas: Array,
        rng: np.random.Generator,
        *,
        episodes: IntArray | None = None,
        trajectories: Sequence[int] = (),
        decimate: int = 5,
    ) -> Rollout:
        """Run one episode per row of ``thetas`` (shape ``(B, L)``) in one vectorized loop.

        ``episodes`` gives each row's episode number within its iteration (the sample's index);
        tasks whose protocol depends on it (the approach task changes its start position every
        five episodes) use it, others ignore it. ``trajectories`` lists the rows whose episode is
        recorded, every ``decimate``-th step.
        """
        arr = check_thetas(self, thetas)
        seeds = np.asarray(rng.integers(0, 2**63 - 1, size=arr.shape[0]), dtype=np.int64)
        return self.evaluate_seeded(
            arr, seeds, episodes=episodes, trajectories=trajectories, decimate=decimate
        )

    def evaluate_seeded(
        self,
        thetas: Array,
        seeds: IntArray,
        *,
        episodes: IntArray | None = None,
        trajectories: Sequence[int] = (),
        decimate: int = 5,
    ) -> Rollout:
        """:meth:`evaluate` with each episode's seed given: row b gets the same return alone."""
        arr = check_thetas(self, thetas)
        return rollout(
            self.id,
            self.model,
            self.policy,
            arr,
            np.asarray(seeds, dtype=np.int64),
            episodes=None if episodes is None else np.asarray(episodes, dtype=np.int64),
            trajectories=trajectories,
            decimate=decimate,
        )


def check_thetas(task: SimTask, thetas: Array) -> Array:
    """Return ``thetas`` as a float (B, L) array, or raise ValueError saying what does not fit."""
    arr = np.asarray(thetas, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    n = len(task.param_names)
    if arr.ndim != 2 or arr.shape[1] != n:
        raise ValueError(
            f"task {task.id!r} takes θ of length {n} ({', '.join(task.param_names)}), "
            f"got an array of shape {np.shape(thetas)}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"task {task.id!r}: θ contains NaN or infinite values")
    return arr
