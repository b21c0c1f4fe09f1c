"""/api/experiments: create, list, read, pause/resume/stop, history, samples, trajectories."""

from __future__ import annotations

import json
from math import ceil
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, Path, Query, Request, Response, status
from starlette.concurrency import run_in_threadpool

from ephe.contract.labels import (
    MAX_LIST_LIMIT,
    MAX_TAGS,
    NEXT_CURSOR_HEADER,
    TOTAL_HEADER,
    ArchivedFilter,
)
from server.bodies import body_doc, json_body
from server.creation import Start, draw_start
from server.deps import Service, ServiceDep
from server.errors import Invalid
from server.fields import MAX_ID, DigitsInt, Tag, Text
from server.hot_route import HotRoute, checked_arguments, fast_args, plain_id, plain_key
from server.idempotency import Answer, IdempotencyKey, Keyed
from server.learner import ExperimentSpec, Lease
from server.lifecycle import ExperimentFilter, Lifecycle
from server.routes.convert import (
    experiment_public,
    history_entry,
    sample_fields,
    sample_public,
)
from server.schemas import (
    ExperimentCreate,
    ExperimentPublic,
    ExperimentStatus,
    HistoryEntry,
    LeaseCreate,
    LeasePublic,
    RejectedPublic,
    SampleDetailPublic,
    SampleListPublic,
    TelemetryCreate,
    errors,
)

router = APIRouter(prefix="/experiments", tags=["experiments"], route_class=HotRoute)

ExperimentId = Annotated[DigitsInt, Path(ge=1, le=MAX_ID, description="the experiment's id")]
Iteration = Annotated[DigitsInt | None, Query(ge=0, le=MAX_ID)]
#: samples per page of a listing: bounds the memory one request can take
MAX_PAGE = 1000


def _answer(answer: Answer) -> Response:
    # "wait" says when to ask again in the body (retry_after) and, for any HTTP client, here
    headers = None if answer.retry_after is None else {"Retry-After": str(ceil(answer.retry_after))}
    return Response(
        answer.body, status_code=answer.status, media_type="application/json", headers=headers
    )


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=ExperimentPublic,
    responses=errors(413),
    openapi_extra=body_doc(ExperimentCreate),
)
async def create_experiment(
    body: Annotated[ExperimentCreate, Depends(json_body(ExperimentCreate))],
    service: ServiceDep,
    idempotency_key: IdempotencyKey = None,
) -> Response:
    """Create an experiment: its first iteration's N samples are drawn at once. Sent again
    with the same ``Idempotency-Key`` and body, it is answered the first answer and creates
    nothing."""
    fields = body.model_dump()
    spec = ExperimentSpec.from_fields(fields)
    keyed = Keyed.of(idempotency_key, "POST /api/experiments", body.model_dump(mode="json"))

    # the method's first state and samples, drawn in a worker thread: on the writer they would
    # hold up every other request; a start the method refuses is refused on the writer, after
    # the Idempotency-Key's checks, as before
    start = await run_in_threadpool(_start_or_refusal, spec)

    def create() -> tuple[Answer, bool]:
        if isinstance(start, Invalid):
            raise start
        view = service.learner.create_experiment(spec, start)
        return Answer(201, experiment_public(view).model_dump_json()), True

    return _answer(await service.writer.call(lambda: service.answers.once(keyed, create)))


def _start_or_refusal(spec: ExperimentSpec) -> Start | Invalid:
    try:
        return draw_start(spec)
    except Invalid as refusal:
        return refusal


@router.get("")
def list_experiments(
    service: ServiceDep,
    request: Request,
    response: Response,
    status: ExperimentStatus | None = None,
    task: Annotated[str | None, Query(max_length=64)] = None,
    method: Annotated[str | None, Query(max_length=64)] = None,
    tag: Annotated[
        list[Tag] | None, Query(max_length=MAX_TAGS, description="has this tag (repeatable)")
    ] = None,
    q: Annotated[
        Text | None, Query(max_length=200, description="in the name or note, any case")
    ] = None,
    archived: Annotated[
        ArchivedFilter, Query(description="exclude (default), only, or include archived ones")
    ] = "exclude",
    limit: Annotated[
        DigitsInt | None, Query(ge=1, le=MAX_LIST_LIMIT, description="per page (default: all)")
    ] = None,
    cursor: Annotated[
        DigitsInt | None,
        Query(ge=0, le=MAX_ID, description=f"the {NEXT_CURSOR_HEADER} of the previous page"),
    ] = None,
) -> list[ExperimentPublic]:
    """The experiments that pass every filter given, in id order; archived ones only when
    asked. Headers: ``X-Total-Count`` (all that pass), and with ``limit`` while more follow,
    ``X-Next-Cursor`` (pass it as ``cursor``) and a ``Link`` to the next page."""
    where = ExperimentFilter(status, task, method, tuple(tag or ()), q, archived)
    page = Lifecycle(service.learner).page(where, cursor, limit)
    response.headers[TOTAL_HEADER] = str(page.total)
    if page.next_cursor is not None:
        response.headers[NEXT_CURSOR_HEADER] = str(page.next_cursor)
        after = request.url.include_query_params(cursor=page.next_cursor)
        response.headers["Link"] = f'<{after.path}?{after.query}>; rel="next"'
    return [experiment_public(v) for v in page.experiments]


@router.get("/{experiment_id}", responses=errors(404))
def get_experiment(experiment_id: ExperimentId, service: ServiceDep) -> ExperimentPublic:
    """One experiment: its distribution now (η, σ), iteration, progress and agents."""
    return experiment_public(service.learner.experiment(experiment_id))


async def _set_status(
    experiment_id: int,
    service: Service,
    action: Literal["pause", "resume", "stop"],
) -> ExperimentPublic:
    view = await service.writer.call(lambda: service.learner.set_status(experiment_id, action))
    return experiment_public(view)


@router.post("/{experiment_id}/pause", responses=errors(404, 409))
async def pause_experiment(experiment_id: ExperimentId, service: ServiceDep) -> ExperimentPublic:
    """No new leases until resumed; results of leased samples are still taken."""
    return await _set_status(experiment_id, service, "pause")


@router.post("/{experiment_id}/resume", responses=errors(404, 409))
async def resume_experiment(experiment_id: ExperimentId, service: ServiceDep) -> ExperimentPublic:
    """Hand out leases again after a pause."""
    return await _set_status(experiment_id, service, "resume")


@router.post("/{experiment_id}/stop", responses=errors(404))
async def stop_experiment(experiment_id: ExperimentId, service: ServiceDep) -> ExperimentPublic:
    """Finish now: agents are told to stop; later results are kept on record, not used."""
    return await _set_status(experiment_id, service, "stop")


_lease_body = json_body(LeaseCreate)


async def _lease_fast(request: Request) -> dict[str, Any] | None:
    """The lease route's arguments for a plain request (server.hot_route), else None."""
    experiment_id = plain_id(request.path_params["experiment_id"])
    plain, key = plain_key(request)
    if experiment_id is None or not plain:
        return None
    return await checked_arguments(
        request, _lease_body, experiment_id=experiment_id, idempotency_key=key
    )


@router.post(
    "/{experiment_id}/samples",
    response_model=LeasePublic,
    responses=errors(404),
    openapi_extra=body_doc(LeaseCreate),
)
@fast_args(_lease_fast)
async def lease_samples(
    experiment_id: ExperimentId,
    body: Annotated[LeaseCreate, Depends(_lease_body)],
    service: ServiceDep,
    idempotency_key: IdempotencyKey = None,
) -> Response:
    """Lease up to ``count`` θ samples of the current iteration (never more than it needs).
    Sent again with the same ``Idempotency-Key`` and body, it is answered the samples of the
    first answer and leases nothing more."""
    route = f"POST /api/experiments/{experiment_id}/samples"
    keyed = Keyed.of(idempotency_key, route, body.model_dump())
    store_id = service.learner.store.store_id

    def lease_now() -> tuple[Answer, bool]:
        lease = service.learner.lease(experiment_id, body.count, body.agent)
        return lease_answer(lease, store_id), bool(lease.samples)

    def once() -> Answer:
        return service.answers.once(keyed, lease_now)

    # A lease lost in a power cut only hands its sample out again: no disk sync needed (its
    # key's record is lost with it, so a repeat leases afresh).
    answer = await service.writer.call(once, sync=False)
    remaining = body.wait
    while answer.retry_after is not None and remaining > 0:
        # Long poll: hold the request until the iteration changes or a lease may have expired.
        pause = min(remaining, answer.retry_after)
        await service.bus.wait_for_change(experiment_id, pause)
        remaining -= pause
        answer = await service.writer.call(once, sync=False)
    return _answer(answer)


def lease_answer(lease: Lease, store_id: str) -> Answer:
    """The lease's JSON, built here: the response model documents it; validating what we
    just built, or decoding each stored θ only to encode it again, would cost more than the
    lease itself. ``store_id`` is hex digits: safe inside a JSON string."""
    head = json.dumps(
        {
            "experiment_id": lease.experiment_id,
            "iteration": lease.iteration,
            "status": lease.status,
            "next": lease.next,
            "retry_after": lease.retry_after,
            "store_id": store_id,
        },
        separators=(",", ":"),
    )
    identity = f'"experiment_id":{lease.experiment_id},"store_id":"{store_id}"'
    samples = ",".join(
        f'{{"id":{s.id},"theta":{s.theta_json},"iteration":{s.iteration},"index":{s.idx},'
        f'"lease_expires_at":{float(s.lease_expires_at or 0.0)!r},{identity}}}'
        for s in lease.samples
    )
    return Answer(200, f'{head[:-1]},"samples":[{samples}]}}', lease.retry_after)


@router.get("/{experiment_id}/history", responses=errors(404))
def get_history(
    experiment_id: ExperimentId,
    service: ServiceDep,
    since: Annotated[
        DigitsInt, Query(ge=0, le=MAX_ID, description="first iteration to include")
    ] = 0,
) -> list[HistoryEntry]:
    """One entry per finished iteration, in order."""
    return [history_entry(u) for u in service.learner.history(experiment_id, since)]


@router.get("/{experiment_id}/samples", responses=errors(404))
def list_samples(
    experiment_id: ExperimentId,
    service: ServiceDep,
    iteration: Iteration = None,
    after: Annotated[
        DigitsInt | None, Query(ge=0, le=MAX_ID, description="list samples after this index")
    ] = None,
    limit: Annotated[DigitsInt, Query(ge=1, le=MAX_PAGE, description="samples per page")] = 500,
) -> SampleListPublic:
    """The samples of an iteration (default: the current one) in index order, without
    trajectories, a page at a time: pass ``next_after`` back as ``after`` for the next page."""
    start = -1 if after is None else after
    it, samples, flags = service.learner.samples(experiment_id, iteration, start, limit)
    now = service.learner.clock()
    return SampleListPublic(
        experiment_id=experiment_id,
        iteration=it,
        samples=[sample_public(s, now, flags.get(s.id, False)) for s in samples],
        next_after=samples[-1].idx if len(samples) == limit else None,
    )


@router.get("/{experiment_id}/trajectory", responses=errors(404))
def get_trajectory(
    experiment_id: ExperimentId,
    service: ServiceDep,
    iteration: Iteration = None,
    which: Literal["best", "latest"] = "best",
) -> SampleDetailPublic:
    """The best-return (or latest) sample with a trajectory of an iteration (default: newest)."""
    sample, trajectory = service.learner.trajectory(experiment_id, iteration, which)
    return SampleDetailPublic(
        **sample_fields(sample, service.learner.clock(), True), metrics=None, trajectory=trajectory
    )


@router.get("/{experiment_id}/rejected", responses=errors(404))
def list_rejected(
    experiment_id: ExperimentId,
    service: ServiceDep,
    limit: Annotated[DigitsInt, Query(ge=1, le=10_000)] = 100,
) -> list[RejectedPublic]:
    """Results refused (stale, conflicting, invalid for the method), newest first."""
    return [
        RejectedPublic(
            id=r.id,
            sample_id=r.sample_id,
            iteration=r.iteration,
            agent=r.agent,
            ret=r.ret,
            reason=r.reason,
            received_at=r.received_at,
        )
        for r in service.learner.rejected(experiment_id, limit)
    ]


@router.post(
    "/{experiment_id}/telemetry",
    status_code=status.HTTP_202_ACCEPTED,
    responses=errors(404, 413),
    openapi_extra=body_doc(TelemetryCreate),
)
async def post_telemetry(
    experiment_id: ExperimentId,
    body: Annotated[TelemetryCreate, Depends(json_body(TelemetryCreate))],
    service: ServiceDep,
) -> dict[str, bool]:
    """A robot's live pose, relayed to the event stream for the dashboard (not stored)."""
    service.learner.require_experiment(experiment_id)  # 404 for an unknown experiment
    pose = {"experiment_id": experiment_id, "agent": body.agent, "pose": body.pose, "t": body.t}
    service.bus.publish("telemetry", pose)
    service.learner.store.relay("telemetry", pose)  # to the other replicas' subscribers
    return {"relayed": True}
