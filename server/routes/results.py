"""/api/results: many results in one request (a sim worker's whole batch)."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Request, Response
from pydantic import TypeAdapter, ValidationError

from server.bodies import OFFLOOP_BYTES, body_doc, json_body, validation_context
from server.deps import ServiceDep
from server.errors import LearnerError, http_status
from server.fields import TOO_LARGE
from server.hot_route import HotRoute, checked_arguments, fast_args
from server.learner import ResultOutcome
from server.posting import post_results as post_results_aside
from server.routes.convert import json_response, result_in
from server.schemas import (
    ResultBatchCreate,
    ResultBatchPublic,
    ResultItemCreate,
    errors,
)

router = APIRouter(prefix="/results", tags=["samples"], route_class=HotRoute)

_ITEMS = TypeAdapter(list[ResultItemCreate])
_ITEM = TypeAdapter(ResultItemCreate)


def _refused_item(raw: dict[str, Any], error: ValidationError) -> dict[str, object]:
    """The answer for an item that is malformed: 422 (413 when too large) in its place."""
    sid = raw.get("sample_id")
    errors = error.errors(include_url=False)
    what = "; ".join(f"{'.'.join(str(p) for p in e['loc']) or 'item'}: {e['msg']}" for e in errors)
    return {
        "sample_id": sid if type(sid) is int else None,
        "status": 413 if any(e["type"] == TOO_LARGE for e in errors) else 422,
        "accepted": False,
        "detail": what,
    }


def _validate(
    raw: list[dict[str, Any]], context: dict[str, Any]
) -> list[ResultItemCreate | dict[str, object]]:
    """Each item validated alone; all at once first, as that is one call when all are good."""
    try:
        return list(_ITEMS.validate_python(raw, strict=True, context=context))
    except ValidationError:
        pass
    items: list[ResultItemCreate | dict[str, object]] = []
    for r in raw:
        try:
            items.append(_ITEM.validate_python(r, strict=True, context=context))
        except ValidationError as e:
            items.append(_refused_item(r, e))
    return items


_batch_body = json_body(ResultBatchCreate)


async def _batch_fast(request: Request) -> dict[str, Any]:
    """The batch route's arguments (server.hot_route): it has nothing but its body."""
    return await checked_arguments(request, _batch_body, request=request)


@router.post(
    "",
    response_model=ResultBatchPublic,
    responses=errors(413),
    openapi_extra=body_doc(ResultBatchCreate),
)
@fast_args(_batch_fast)
async def post_results(
    body: Annotated[ResultBatchCreate, Depends(_batch_body)],
    service: ServiceDep,
    request: Request,
) -> Response:
    """Report the returns of many leased samples at once. Each result is judged exactly as
    ``POST /api/samples/{id}/result`` would judge it alone (idempotent, 409 for a conflict or
    an iteration that is over, 422 for a malformed item, kept on record), and its outcome is
    listed with the status that route would have answered; one refused result never undoes
    another. All of them are durable when the answer arrives."""
    context = validation_context(request)
    if int(request.headers.get("content-length") or 0) > OFFLOOP_BYTES:
        checked = await asyncio.to_thread(_validate, body.results, context)
    else:
        checked = _validate(body.results, context)
    items = [(r.sample_id, result_in(r)) for r in checked if isinstance(r, ResultItemCreate)]
    done = await post_results_aside(service.learner, service.writer, items) if items else []
    outcomes = iter(done)
    answers = []
    for r in checked:
        answers.append(_item(r.sample_id, next(outcomes)) if isinstance(r, ResultItemCreate) else r)
    return json_response({"results": answers})


def _item(sample_id: int, outcome: ResultOutcome | LearnerError) -> dict[str, object]:
    if isinstance(outcome, LearnerError):
        return {
            "sample_id": sample_id,
            "status": http_status(outcome),
            "accepted": False,
            "detail": str(outcome),
        }
    return {
        "sample_id": sample_id,
        "status": 200,
        "accepted": True,
        "experiment_id": outcome.experiment_id,
        "iteration": outcome.iteration,
        "return": outcome.ret,
        "completed_iteration": outcome.completed_iteration,
    }
