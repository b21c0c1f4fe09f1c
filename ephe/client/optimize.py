"""``optimize(f, eta0, sigma0)``: the learner on a Python function instead of a robot.

For a user with a function ``f(θ) -> float`` to maximize: an experiment is created on the
learner (``server=URL``, or with ``server=None`` a learner of its own started for the call,
:mod:`ephe.client.local_server`), and this process leases each iteration's θ samples,
evaluates ``f`` on them here and posts the returns, until the experiment has run its
``iterations``. Everything is on record on the server as for any agent (the experiment's
history, every sample and return), so a dashboard can watch the run.

θ reaches ``f`` as a list of floats (the wire's form: the client needs no numpy);
``np.asarray(theta)`` makes it an array. With ``batch=True``, ``f`` takes the list of a whole
lease's θ and returns one value per θ, which lets a vectorized function evaluate them at once.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

from ephe.client.learner import LearnerClient, result_body
from ephe.client.local_server import LocalServer
from ephe.contract import HistoryRow, LeasedSample, ResultItem, experiment_body
from ephe.contract.tasks import DEFAULT_METHOD

#: the task name of experiments made by optimize (the server treats a task as a name)
TASK = "function"
#: seconds a lease request may wait on the server for the next iteration
LONG_POLL = 5.0

Theta = list[float]


@dataclass(frozen=True)
class OptimizeResult:
    """What ``optimize`` found, and where its record is."""

    experiment_id: int
    #: the learner's URL; None when it was optimize's own, now stopped (its store with it,
    #: unless ``db`` kept it)
    server: str | None
    best_theta: tuple[float, ...]  # the θ with the highest return evaluated
    best_return: float
    eta: tuple[float, ...]  # the search distribution's mean at the end
    sigma: tuple[float, ...]  # and its SD
    iterations: int  # updates made
    evaluations: int  # calls of f (θ evaluated) by this call
    history: tuple[HistoryRow, ...]  # one row per update: returns, η, σ, baseline, ...


@dataclass
class _Best:
    theta: tuple[float, ...] = ()
    ret: float = -math.inf
    evaluations: int = 0


def optimize(
    f: Callable[[Theta], float] | Callable[[list[Theta]], Sequence[float]],
    eta0: Sequence[float],
    sigma0: Sequence[float],
    *,
    method: str = DEFAULT_METHOD,
    n_per_iteration: int = 20,
    iterations: int = 50,
    server: str | None = None,
    token: str | None = None,
    seed: int | None = None,
    batch: bool = False,
    name: str = "optimize",
    param_names: Sequence[str] | None = None,
    options: Mapping[str, Any] | None = None,
    db: Path | None = None,
    agent: str = "optimize",
) -> OptimizeResult:
    """Maximize ``f`` from the search distribution N(η₀, diag(σ₀²)) with ``method``.

    ``n_per_iteration`` θ per update, ``iterations`` updates. ``server`` is a running
    learner's URL (``token`` its bearer token), or None to start one for this call (needs the
    ``server`` extra). ``seed`` makes the run repeatable. ``param_names`` default to
    ``x0, x1, ...``; ``options`` are the method's (``GET /api/methods``); ``db`` keeps the own
    learner's store in that file. Raises ValueError for a non-finite value of ``f``, and the
    client's :class:`~ephe.client.ServerError` for what the learner refuses (say, a method's
    options).
    """
    if len(eta0) != len(sigma0):
        raise ValueError(f"eta0 has {len(eta0)} values and sigma0 {len(sigma0)}: need one each")
    names = list(param_names) if param_names is not None else [f"x{i}" for i in range(len(eta0))]
    body = experiment_body(
        name=name,
        task=TASK,
        method=method,
        param_names=names,
        eta0=eta0,
        sigma0=sigma0,
        n_per_iteration=n_per_iteration,
        options=options,
        max_iterations=iterations,
        seed=seed,
    )
    if server is not None:
        with LearnerClient(server, token=token) as client:
            return _run(client, body, f, batch, agent, server)
    with LocalServer(db) as local, LearnerClient(local.url, token=local.token) as client:
        return _run(client, body, f, batch, agent, None)


def _run(
    client: LearnerClient,
    body: Any,
    f: Callable[..., Any],
    batch: bool,
    agent: str,
    server: str | None,
) -> OptimizeResult:
    experiment_id = client.create_experiment(body)["id"]
    count = int(body["n_per_iteration"])
    best = _Best()
    while True:
        lease = client.lease(experiment_id, count, agent, wait=LONG_POLL)
        if lease["next"] == "stop":
            break
        samples = lease["samples"]
        if samples:
            client.post_results(_evaluated(f, batch, samples, agent, best))
    experiment = client.experiment(experiment_id)
    history = client.history(experiment_id)
    return OptimizeResult(
        experiment_id=experiment_id,
        server=server,
        best_theta=best.theta,
        best_return=best.ret,
        eta=tuple(experiment["eta"]),
        sigma=tuple(experiment["sigma"]),
        iterations=len(history),
        evaluations=best.evaluations,
        history=tuple(history),
    )


def _evaluated(
    f: Callable[..., Any], batch: bool, samples: list[LeasedSample], agent: str, best: _Best
) -> list[ResultItem]:
    """The results of ``f`` on the leased θ, each echoing its sample's identity."""
    thetas = [list(s["theta"]) for s in samples]
    values = [float(v) for v in f(thetas)] if batch else [float(f(t)) for t in thetas]
    if len(values) != len(thetas):
        raise ValueError(f"f returned {len(values)} values for a batch of {len(thetas)} θ")
    items: list[ResultItem] = []
    for s, theta, value in zip(samples, thetas, values, strict=True):
        if not math.isfinite(value):
            raise ValueError(f"f returned {value} at θ = {theta}: returns must be finite")
        best.evaluations += 1
        if value > best.ret:
            best.theta, best.ret = tuple(theta), value
        answered = result_body(
            value, agent=agent, store_id=s.get("store_id"), experiment_id=s.get("experiment_id")
        )
        items.append(cast(ResultItem, {**answered, "sample_id": s["id"]}))
    return items
