"""Why a result cannot be used: the rules that refuse a result, each with its message.

A refused result is kept on record (``rejected_results``) by the learner and not used in the
update it was refused from; a late one (:func:`is_late`) is pooled by the reuse methods in the
next update (:mod:`server.late`).
"""

from __future__ import annotations

from typing import Any

from server.errors import Conflict, Invalid
from server.records import ResultIn
from server.store import ExperimentRow, SampleRow
from server.strategies.base import Strategy

#: the words that mark a late result's reason (a return of a θ whose iteration closed
#: without it): :mod:`server.late` finds such results by them
LATE = "which is over"


def is_late(reason: str) -> bool:
    """Whether a kept refusal's ``reason`` is :func:`refusal`'s for a late result."""
    return f", {LATE} (the experiment is at iteration " in reason


def refusal(
    sample: SampleRow, row: ExperimentRow, strategy: Strategy[Any], result: ResultIn
) -> Conflict | Invalid | None:
    """Why a result cannot be used, or None when it can (or was already: the same post)."""
    ret = result.ret
    if result.experiment_id is not None and result.experiment_id != sample.experiment_id:
        return Conflict(
            f"the result names experiment {result.experiment_id}, but sample {sample.id} "
            f"belongs to experiment {sample.experiment_id}; this result is kept on record "
            "and not used"
        )
    if sample.ret is not None:
        if sample.ret == ret:
            return None
        if sample.iteration < row.iteration:
            return Conflict(
                f"sample {sample.id} belongs to iteration {sample.iteration}, {LATE} "
                f"(the experiment is at iteration {row.iteration}); this result is kept on "
                "record and not used in this iteration's update; the reuse methods pool it "
                "in the next update"
            )
        return Conflict(
            f"sample {sample.id} already has the return {sample.ret!r} (from agent "
            f"{sample.agent!r}); the different return {ret!r} is kept on record and not used"
        )
    if row.status == "finished":
        return Conflict(
            f"experiment {row.id} was stopped before sample {sample.id}'s iteration "
            "completed; this result is kept on record and not used"
        )
    if strategy.requires_positive_returns and ret <= 0:
        return Invalid(
            f"method {row.method!r} weights samples by their raw return, which its "
            f"derivation (Jensen's inequality, Eq. 2) needs strictly positive; got {ret!r}. "
            "Shift the reward to be positive or use a baseline method such as 'ephe-ab-mean'"
        )
    return None
