"""/api/experiments/{id}/export: every sample and update as CSV or JSON Lines, streamed."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query
from fastapi.responses import StreamingResponse
from starlette.concurrency import run_in_threadpool

from ephe.contract.export import ExportFormat, ExportTable, export_filename
from server.deps import ServiceDep
from server.export import export_chunks, require_exportable
from server.routes.experiments import ExperimentId
from server.schemas import errors

router = APIRouter(prefix="/experiments", tags=["experiments"])

MEDIA_TYPES: dict[ExportFormat, str] = {
    "csv": "text/csv; charset=utf-8",
    "jsonl": "application/jsonl; charset=utf-8",
}


@router.get(
    "/{experiment_id}/export",
    responses={
        **errors(404),
        200: {
            "description": "the export, streamed",
            "content": {"text/csv": {}, "application/jsonl": {}},
        },
    },
)
async def export_experiment(
    experiment_id: ExperimentId,
    service: ServiceDep,
    format: Annotated[ExportFormat, Query(description="csv or jsonl")] = "csv",
    table: Annotated[
        ExportTable | None,
        Query(
            description="csv: samples (default) or updates; jsonl: only this table (default: "
            "the experiment, then every sample, then every update)"
        ),
    ] = None,
) -> StreamingResponse:
    """Every sample (iteration, index, θ per parameter name, return, agents, lease and answer
    times, status, metrics) or every update (η, σ, baseline, discarded, mean, SD...), read a
    page at a time off the event loop and streamed."""
    store = service.learner.store
    row = await run_in_threadpool(require_exportable, store, experiment_id)
    # a plain generator: Starlette runs each step (a page read and encoded) in its thread pool
    chunks = export_chunks(store, row, format, table, service.learner.clock)
    shown = table or ("samples" if format == "csv" else None)
    name = export_filename(experiment_id, shown, format)
    return StreamingResponse(
        chunks,
        media_type=MEDIA_TYPES[format],
        headers={"Content-Disposition": f'attachment; filename="{name}"'},
    )
