"""An experiment's start, computed off the writer: its method's first state and samples.

Creating an experiment runs its method's ``init`` and its first ``ask`` (for CMA-ES at
dimension 256 a decomposition of a 256 × 256 covariance; the first CMA-ES experiment a
server creates also imports the library, which takes a second and more). On the writer that
would hold up every other request, the leases of other experiments included, so the route
draws the start in a worker thread and the writer only inserts it, as :mod:`server.posting`
does for updates. Pure: the same spec and seed draw the same start wherever it runs.
"""

from __future__ import annotations

import secrets
from dataclasses import dataclass
from typing import Any

import numpy as np

from server.errors import Invalid
from server.iteration import draw
from server.records import ExperimentSpec
from server.store import dumps
from server.strategies import get_strategy
from server.strategies.base import Strategy
from server.strategies.options import MethodOptions


@dataclass(frozen=True)
class Start:
    """What a new experiment begins with: options, seed, state, generator and samples."""

    options: MethodOptions
    seed: int
    state_json: dict[str, Any]
    rng_state: dict[str, Any]
    #: the first iteration's θ rows, already as the store's JSON texts
    theta_texts: list[str]


def strategy_of(method: str) -> Strategy[Any]:
    try:
        return get_strategy(method)
    except KeyError as e:
        raise Invalid(str(e.args[0])) from None


def draw_start(spec: ExperimentSpec) -> Start:
    """The experiment's first search state and its first iteration's N samples; raises
    :class:`Invalid` with the method's words for a start it cannot take."""
    strategy = strategy_of(spec.method)
    options = spec.method_options(strategy)
    # An unseeded experiment still gets a recorded seed, so every run can be replayed.
    seed = spec.seed if spec.seed is not None else secrets.randbits(63)
    rng = np.random.Generator(np.random.PCG64(seed))
    eta0 = np.asarray(spec.eta0, dtype=np.float64)
    sigma0 = np.asarray(spec.sigma0, dtype=np.float64)
    try:
        state = strategy.init(eta0, sigma0, options, rng)
        thetas = draw(strategy, state, rng, spec.n_per_iteration, options, spec.bounds)
    except ValueError as e:
        raise Invalid(f"{spec.method}: {e}") from None
    texts = [dumps(t) for t in thetas.tolist()]
    return Start(options, seed, state.to_json(), dict(rng.bit_generator.state), texts)
