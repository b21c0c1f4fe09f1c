"""What a task model declares about its episodes, and the base the models share."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt

from ephe.contract import Geometry


@dataclass(frozen=True)
class EpisodeSpec:
    """What a model declares about its episodes, read by the rollout, the gym wrapper and the
    dashboard: control period, length, noise columns, action box, recorded fields, geometry."""

    dt: float  # s, the control period
    max_steps: int
    n_noise: int  # standard normal draws per step
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    trajectory_fields: tuple[str, ...]
    geometry: Geometry
    #: |o_i| ≤ observation_limits[i] for every observation an episode shows, terminal ones
    #: included; inf where the model has no bound (sensor noise, velocities). None: no bounds.
    observation_limits: tuple[float, ...] | None = None


@dataclass(frozen=True)
class ModelBase:
    """The base of the task models: the :class:`EpisodeModel` properties from one
    :class:`EpisodeSpec`, which each model builds from its parameters in :meth:`episode_spec`
    (computed once per instance)."""

    def episode_spec(self) -> EpisodeSpec:
        raise NotImplementedError

    @cached_property
    def spec(self) -> EpisodeSpec:
        return self.episode_spec()

    @property
    def dt(self) -> float:
        return self.spec.dt

    @property
    def max_steps(self) -> int:
        return self.spec.max_steps

    @property
    def n_noise(self) -> int:
        return self.spec.n_noise

    @property
    def action_low(self) -> npt.NDArray[np.float64]:
        return np.array(self.spec.action_low)

    @property
    def action_high(self) -> npt.NDArray[np.float64]:
        return np.array(self.spec.action_high)

    @property
    def trajectory_fields(self) -> tuple[str, ...]:
        return self.spec.trajectory_fields

    @property
    def geometry(self) -> Geometry:
        return self.spec.geometry

    @property
    def observation_limits(self) -> tuple[float, ...] | None:
        return self.spec.observation_limits
