"""From the learner's records to the public schemas."""

from __future__ import annotations

import json
from typing import Any

from fastapi import Response

from server.learner import ExperimentView, ResultIn
from server.records import sample_status
from server.schemas import (
    AgentPublic,
    ExperimentPublic,
    HistoryEntry,
    ProgressPublic,
    ResultCreate,
    SamplePublic,
)
from server.store import SampleRow, UpdateRow


def experiment_public(view: ExperimentView) -> ExperimentPublic:
    row = view.row
    return ExperimentPublic(
        **row.fields(),
        eta=list(view.eta),
        sigma=list(view.sigma),
        progress=ProgressPublic(
            answered=view.progress.answered, leased=view.progress.leased, free=view.progress.free
        ),
        agents=[
            AgentPublic(name=a.name, last_seen=a.last_seen, answered=a.answered)
            for a in view.agents
        ],
    )


def result_in(body: ResultCreate) -> ResultIn:
    """A posted result (alone or as a batch item) as the learner takes it."""
    return ResultIn(
        ret=body.ret,
        agent=body.agent,
        metrics=body.metrics,
        trajectory=body.trajectory,
        store_id=body.store_id,
        experiment_id=body.experiment_id,
    )


def sample_fields(sample: SampleRow, now: float, has_trajectory: bool) -> dict[str, Any]:
    return {
        "id": sample.id,
        "experiment_id": sample.experiment_id,
        "iteration": sample.iteration,
        "index": sample.idx,
        "theta": list(sample.theta),
        "status": sample_status(sample, now),
        "lease_agent": sample.lease_agent,
        "lease_expires_at": sample.lease_expires_at,
        "lease_count": sample.lease_count,
        "return": sample.ret,
        "agent": sample.agent,
        "answered_at": sample.answered_at,
        "has_trajectory": has_trajectory,
    }


def sample_public(sample: SampleRow, now: float, has_trajectory: bool) -> SamplePublic:
    return SamplePublic(**sample_fields(sample, now, has_trajectory))


def history_entry(u: UpdateRow) -> HistoryEntry:
    return HistoryEntry(
        iteration=u.iteration,
        returns=list(u.returns),
        mean=u.mean,
        sd=u.sd,
        se=u.se,
        discarded=u.discarded,
        baseline=u.baseline,
        eta=list(u.eta),
        sigma=list(u.sigma),
        weights=list(u.weights),
        note=u.note,
        finished_at=u.finished_at,
    )


def json_response(content: Any, status_code: int = 200) -> Response:
    return Response(
        json.dumps(content, allow_nan=False, separators=(",", ":")),
        status_code=status_code,
        media_type="application/json",
    )
