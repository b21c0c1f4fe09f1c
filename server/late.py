"""Late results: returns of a θ whose iteration closed without them, given a use.

A result posted after its iteration's update (the agent's lease expired, the sample was leased
again and answered by another agent) is refused and kept on record (:mod:`server.refusal`).
Its θ was drawn from that iteration's distribution, which is on record too (the experiment's
η₀, σ₀ for iteration 0, else the update that started the iteration), so it is a sample an
importance-weighted update can use like the samples of its history. :func:`late_entries`
reads the late results received since the last update, grouped by origin iteration, for the
next update of a reuse method (:func:`server.strategies.reuse.with_late`): each is used in that
one update. A late result received in the same clock tick as the last update finished is not
used (it cannot be told from one received before it).
"""

from __future__ import annotations

from typing import Any

from server.refusal import is_late
from server.store import ExperimentRow, Reader, RejectedRow
from server.strategies.registry import get_strategy
from server.strategies.reuse import Reuse


def late_entries(tx: Reader, row: ExperimentRow) -> tuple[dict[str, Any], ...]:
    """Per origin iteration: its distribution (eta, sigma) and its late θ and returns."""
    strategy = get_strategy(row.method)
    if row.iteration == 0 or not isinstance(strategy, Reuse):
        return ()
    last = tx.updates(row.id, since=row.iteration - 1)[0]
    refused = [
        r
        for r in tx.rejected_after(row.id, last.finished_at)
        if is_late(r.reason)
        and r.iteration < row.iteration
        # a weighting that needs R > 0 refuses such returns from the batch: not from the pool
        and (r.ret > 0 or not strategy.requires_positive_returns)
    ]
    by_iteration: dict[int, list[RejectedRow]] = {}
    for r in refused:
        by_iteration.setdefault(r.iteration, []).append(r)
    return tuple(_entry(tx, row, j, rs) for j, rs in sorted(by_iteration.items()))


def _entry(
    tx: Reader, row: ExperimentRow, iteration: int, refused: list[RejectedRow]
) -> dict[str, Any]:
    if iteration == 0:
        eta, sigma = row.eta0, row.sigma0
    else:
        started = tx.updates(row.id, since=iteration - 1)[0]
        eta, sigma = started.eta, started.sigma
    thetas = []
    for r in refused:
        sample = tx.sample(r.sample_id)
        assert sample is not None  # a refusal is recorded only for a sample that exists
        thetas.append(list(sample.theta))
    return {
        "eta": list(eta),
        "sigma": list(sigma),
        "thetas": thetas,
        "returns": [r.ret for r in refused],
    }
