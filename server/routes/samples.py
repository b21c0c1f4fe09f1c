"""/api/samples: post a result, renew a lease, read one sample with its trajectory."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Path, Request, Response

from server.bodies import body_doc, json_body
from server.deps import ServiceDep
from server.fields import MAX_ID, DigitsInt
from server.hot_route import HotRoute, checked_arguments, fast_args, plain_id
from server.posting import post_result as post_result_aside
from server.routes.convert import json_response, result_in, sample_fields
from server.schemas import (
    LeaseRenewCreate,
    ResultCreate,
    ResultPublic,
    SampleDetailPublic,
    SampleLeasePublic,
    errors,
)

router = APIRouter(prefix="/samples", tags=["samples"], route_class=HotRoute)

SampleId = Annotated[DigitsInt, Path(ge=1, le=MAX_ID, description="the sample's id")]


_result_body = json_body(ResultCreate)


async def _result_fast(request: Request) -> dict[str, Any] | None:
    """The result route's arguments for a plain request (server.hot_route), else None."""
    sample_id = plain_id(request.path_params["sample_id"])
    if sample_id is None:
        return None
    return await checked_arguments(request, _result_body, sample_id=sample_id)


# Writes go through the group-commit writer (server.writer); reads run in the thread pool.
@router.post(
    "/{sample_id}/result",
    response_model=ResultPublic,
    responses=errors(404, 409, 413),
    openapi_extra=body_doc(ResultCreate),
)
@fast_args(_result_fast)
async def post_result(
    sample_id: SampleId,
    body: Annotated[ResultCreate, Depends(_result_body)],
    service: ServiceDep,
) -> Response:
    """Report R(h) of a leased sample. The same post twice counts once and is answered the
    same; a different return for an answered sample, or a result for an iteration that is over,
    is 409 and kept on record."""
    result = result_in(body)
    outcome = await post_result_aside(service.learner, service.writer, sample_id, result)
    return json_response(
        {
            "sample_id": outcome.sample_id,
            "experiment_id": outcome.experiment_id,
            "iteration": outcome.iteration,
            "return": outcome.ret,
            "accepted": True,
            "completed_iteration": outcome.completed_iteration,
        }
    )


@router.post(
    "/{sample_id}/lease", responses=errors(404, 409), openapi_extra=body_doc(LeaseRenewCreate)
)
async def renew_lease(
    sample_id: SampleId,
    body: Annotated[LeaseRenewCreate, Depends(json_body(LeaseRenewCreate))],
    service: ServiceDep,
) -> SampleLeasePublic:
    """Extend the lease of a sample still being run (long robot episodes)."""
    s = await service.writer.call(
        lambda: service.learner.extend_lease(sample_id, body.agent), sync=False
    )
    return SampleLeasePublic(
        id=s.id,
        theta=list(s.theta),
        iteration=s.iteration,
        index=s.idx,
        lease_expires_at=s.lease_expires_at or 0.0,
        experiment_id=s.experiment_id,
        store_id=service.learner.store.store_id,
    )


@router.get("/{sample_id}", responses=errors(404))
def get_sample(sample_id: SampleId, service: ServiceDep) -> SampleDetailPublic:
    """One sample with its return, metrics and trajectory."""
    sample, metrics, trajectory = service.learner.sample(sample_id)
    return SampleDetailPublic(
        **sample_fields(sample, service.learner.clock(), trajectory is not None),
        metrics=metrics,
        trajectory=trajectory,
    )
