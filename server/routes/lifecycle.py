"""/api/experiments/{id}: labels (PATCH), archive and unarchive, delete."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Query

from server.bodies import body_doc, json_body
from server.deps import Service, ServiceDep
from server.lifecycle import Lifecycle
from server.routes.convert import experiment_public
from server.routes.experiments import ExperimentId
from server.schemas import DeletionPublic, ExperimentPatch, ExperimentPublic, errors

router = APIRouter(prefix="/experiments", tags=["experiments"])


def lifecycle(service: Service) -> Lifecycle:
    return Lifecycle(service.learner)


@router.patch(
    "/{experiment_id}", responses=errors(404, 413), openapi_extra=body_doc(ExperimentPatch)
)
async def label_experiment(
    experiment_id: ExperimentId,
    body: Annotated[ExperimentPatch, Depends(json_body(ExperimentPatch))],
    service: ServiceDep,
) -> ExperimentPublic:
    """Change the name, tags or note; a field left out (or null) is kept."""
    labels = body.model_dump(exclude_none=True)
    view = await service.writer.call(lambda: lifecycle(service).label(experiment_id, labels))
    return experiment_public(view)


@router.post("/{experiment_id}/archive", responses=errors(404))
async def archive_experiment(experiment_id: ExperimentId, service: ServiceDep) -> ExperimentPublic:
    """Hide it from the default list and hand out no more leases (agents are told to stop);
    results of leases already out are still accepted. Its status is kept."""
    view = await service.writer.call(lambda: lifecycle(service).archive(experiment_id, True))
    return experiment_public(view)


@router.post("/{experiment_id}/unarchive", responses=errors(404))
async def unarchive_experiment(
    experiment_id: ExperimentId, service: ServiceDep
) -> ExperimentPublic:
    """Show it in the default list again, as it was; a running one hands out leases again."""
    view = await service.writer.call(lambda: lifecycle(service).archive(experiment_id, False))
    return experiment_public(view)


@router.delete("/{experiment_id}", responses=errors(404, 409))
async def delete_experiment(
    experiment_id: ExperimentId,
    service: ServiceDep,
    force: Annotated[bool, Query(description="delete even while agents hold live leases")] = False,
) -> DeletionPublic:
    """Remove the experiment and all its samples, updates and refused results, in one
    transaction. Refused with 409, naming them, while agents hold live leases, unless
    ``force=true``."""
    gone = await service.writer.call(lambda: lifecycle(service).delete(experiment_id, force=force))
    return DeletionPublic(
        experiment_id=gone.experiment_id,
        removed=dict(gone.removed),
        live_leases=dict(gone.live_leases),
    )
