"""The end of an iteration: the update from its N returns and the draw of the next N samples.

Both happen inside the transaction that accepts the iteration's last result (see
:class:`server.learner.Learner`), so the result, the update it completes, the next iteration's
samples and the random stream's new state are committed together or not at all.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from server.bounds import Bounds
from server.late import late_entries
from server.store import ExperimentRow, Reader, Status, UpdateRow, Writer, dumps
from server.strategies import scaling
from server.strategies.base import SearchState, Strategy
from server.strategies.options import MethodOptions
from server.strategies.reuse import with_late


def generator(rng_state: Mapping[str, Any]) -> np.random.Generator:
    """The experiment's random stream (PCG64), continued from its stored state."""
    bit = np.random.PCG64()
    bit.state = dict(rng_state)  # type: ignore[assignment]
    return np.random.Generator(bit)


def return_stats(returns: Sequence[float]) -> tuple[float, float, float]:
    """Mean, SD (ddof = 1, the sample SD the paper's MATLAB reports) and SE of the returns."""
    arr = np.asarray(returns, dtype=np.float64)
    n = arr.size
    # in units of 2ᵉ: exact, and finite for any finite returns (two of 1e308 overflow a sum)
    e = scaling.exponent(arr)
    scaled = scaling.down(arr, e)
    sd = float(scaled.std(ddof=1)) if n > 1 else 0.0
    mean, sd_up, se = scaling.up(np.array([scaled.mean(), sd, sd / math.sqrt(n)]), e)
    return float(mean), float(sd_up), float(se)


def draw(
    strategy: Strategy[Any],
    state: SearchState,
    rng: np.random.Generator,
    n: int,
    options: MethodOptions,
    bounds: Bounds | None,
) -> np.ndarray[Any, np.dtype[np.float64]]:
    """``n`` θ samples of the search distribution, inside ``bounds`` when there are any."""
    thetas = strategy.ask(state, rng, n, options)
    if bounds is None:
        return thetas
    return bounds.apply(thetas, lambda k: strategy.ask(state, rng, k, options))


@dataclass(frozen=True)
class UpdateInputs:
    """Everything an iteration's update depends on, read in the transaction of its last
    result: the update is a pure function of these, so it can be computed anywhere. The θ
    rows and the state are the store's JSON texts: decoding them (2 ms and more for CMA-ES
    at L = 256) is part of the work done off the writer."""

    experiment_id: int
    iteration: int
    method: str
    options: dict[str, Any]
    theta_texts: tuple[str, ...]
    returns: tuple[float, ...]
    state_text: str
    rng_state: dict[str, Any]
    n_per_iteration: int
    n_params: int
    bounds: dict[str, Any] | None
    finishes: bool
    #: late results to pool in this update (:mod:`server.late`), per origin iteration
    late: tuple[dict[str, Any], ...] = ()

    @classmethod
    def read(cls, tx: Reader, row: ExperimentRow, returns: Sequence[float]) -> UpdateInputs:
        state_text, rng_state = tx.search_state_text(row.id)
        return cls(
            experiment_id=row.id,
            iteration=row.iteration,
            method=row.method,
            options=row.options,
            theta_texts=tuple(tx.iteration_theta_texts(row.id, row.iteration)),
            returns=tuple(returns),
            state_text=state_text,
            rng_state=json.loads(rng_state),
            n_per_iteration=row.n_per_iteration,
            n_params=len(row.param_names),
            bounds=row.bounds,
            finishes=row.max_iterations is not None and row.iteration + 1 >= row.max_iterations,
            late=late_entries(tx, row),
        )


@dataclass(frozen=True)
class PreparedUpdate:
    """An update computed from :class:`UpdateInputs`, ready to be written."""

    inputs: UpdateInputs
    update: UpdateRow
    #: the new search state, already as the JSON text the store keeps (it can be large:
    #: encoding it is part of the work done off the writer)
    state_text: str
    rng_state: dict[str, Any]
    #: the next iteration's θ rows, already as the store's JSON texts (None: it finished)
    next_theta_texts: list[str] | None


class UpdateNeeded(Exception):
    """Raised instead of writing a result that completes its iteration when the caller asked
    to compute updates off the writer: compute :func:`prepare_update` from ``inputs``
    elsewhere and post the result again with it (it is then written with its update in one
    transaction, if the iteration's returns are still those the update was computed from)."""

    def __init__(self, sample_id: int, inputs: UpdateInputs) -> None:
        super().__init__(f"sample {sample_id} completes iteration {inputs.iteration}")
        self.sample_id = sample_id
        self.inputs = inputs


def prepare_update(strategy: Strategy[Any], inputs: UpdateInputs, now: float) -> PreparedUpdate:
    """The update of a complete iteration and the next iteration's samples (pure: the
    expensive part, which may run off the writer)."""
    state = SearchState.from_json(json.loads(inputs.state_text))
    if inputs.late:  # read only for the reuse methods
        state = with_late(state, inputs.late)
    returns = list(inputs.returns)
    options = strategy.parse_options(inputs.options, inputs.n_per_iteration, inputs.n_params)
    thetas = np.array([json.loads(t) for t in inputs.theta_texts], dtype=np.float64)
    new_state, info = strategy.tell(state, thetas, np.asarray(returns), options)
    mean, sd, se = return_stats(returns)
    update = UpdateRow(
        experiment_id=inputs.experiment_id,
        iteration=inputs.iteration,
        returns=inputs.returns,
        mean=mean,
        sd=sd,
        se=se,
        discarded=int(info.discarded),
        baseline=None if info.baseline is None else float(info.baseline),
        eta=tuple(float(v) for v in new_state.eta),
        sigma=tuple(float(v) for v in new_state.sigma),
        weights=tuple(float(v) for v in info.weights),
        note=info.note,
        finished_at=now,
    )
    rng = generator(inputs.rng_state)
    next_theta_texts = None
    if not inputs.finishes:
        bounds = None if inputs.bounds is None else Bounds.from_json(inputs.bounds)
        drawn = draw(strategy, new_state, rng, inputs.n_per_iteration, options, bounds)
        next_theta_texts = [dumps(t) for t in drawn.tolist()]
    return PreparedUpdate(
        inputs, update, dumps(new_state.to_json()), dict(rng.bit_generator.state), next_theta_texts
    )


def complete_iteration(
    tx: Writer,
    row: ExperimentRow,
    strategy: Strategy[Any],
    now: float,
    prepared: PreparedUpdate | None = None,
) -> dict[str, Any]:
    """Update the distribution from a complete iteration and start the next one, using
    ``prepared`` if it was computed from this very iteration's returns; return the update as
    the event ``update`` carries it."""
    returns = [float(r) for r in tx.iteration_returns(row.id, row.iteration) if r is not None]
    if (
        prepared is None
        or (prepared.inputs.experiment_id, prepared.inputs.iteration) != (row.id, row.iteration)
        or prepared.inputs.returns != tuple(returns)
        or prepared.inputs.late != late_entries(tx, row)
    ):
        prepared = prepare_update(strategy, UpdateInputs.read(tx, row, returns), now)
    update = replace(prepared.update, finished_at=now)
    tx.insert_update(update)
    iteration = row.iteration + 1
    status: Status = "finished" if prepared.inputs.finishes else row.status
    if prepared.next_theta_texts is not None:
        tx.insert_samples(row.id, iteration, prepared.next_theta_texts)
    tx.save_search_state(
        row.id,
        iteration=iteration,
        status=status,
        state=prepared.state_text,
        rng_state=prepared.rng_state,
        now=now,
    )
    return {**update_json(update), "status": status}


def update_json(u: UpdateRow) -> dict[str, Any]:
    """An update as JSON: every field but the experiment's id, vectors as lists."""
    return {
        f.name: list(v) if isinstance(v := getattr(u, f.name), tuple) else v
        for f in fields(u)
        if f.name != "experiment_id"
    }
