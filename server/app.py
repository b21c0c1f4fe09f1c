"""``create_app(settings)``: the FastAPI application, its lifespan and its error mapping."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import Depends, FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError

from server.deps import Service, require_token
from server.error_answers import ErrorResponse, learner_answer, store_answer
from server.errors import LearnerError
from server.events import EventBus
from server.fast_path import Endpoint, HotPath, LearnerApp, hot_routes
from server.gate import Gate
from server.idempotency import Answers
from server.last_resort import LastResort
from server.learner import Learner
from server.openapi import document, operation_id, serve_docs
from server.posting import UpdatePool
from server.routes import events, experiments, export, info, lifecycle, methods, results, samples
from server.schemas import (
    ExperimentCreate,
    Health,
    LeaseCreate,
    LeaseRenewCreate,
    ResultBatchCreate,
    ResultCreate,
    ResultItemCreate,
    TelemetryCreate,
    errors,
)
from server.settings import Settings
from server.store import Store
from server.store.faults import StoreFault
from server.throttle import FailureThrottle
from server.writer import GroupWriter

#: where the routers hang
API_PREFIX = "/api"
#: a 422 repeats what the client sent up to this size (not a refused 4 MB trajectory)
MAX_ECHO_CHARS = 2000


def _json_safe(value: Any) -> Any:
    """``value`` if JSON (UTF-8) can carry it, else its ``repr`` (NaN, a lone surrogate)."""
    try:
        json.dumps(value, allow_nan=False, ensure_ascii=False).encode()
    except (TypeError, ValueError):
        return ascii(value)
    return value


def validation_details(exc: RequestValidationError) -> list[dict[str, Any]]:
    """FastAPI's error list, with inputs the client sent that JSON cannot carry (NaN) as text."""
    details = []
    for error in exc.errors():
        item = {k: _json_safe(error[k]) for k in ("type", "loc", "msg") if k in error}
        if "input" in error:
            shown = _json_safe(jsonable_encoder(error["input"]))
            text = json.dumps(shown)
            if len(text) > MAX_ECHO_CHARS:
                shown = f"({len(text)} characters, not repeated here)"
            item["input"] = shown
        if "ctx" in error:
            item["ctx"] = _json_safe(jsonable_encoder(error["ctx"]))
        details.append(item)
    return details


def create_app(settings: Settings) -> LearnerApp:
    """Build the service. Nothing is opened until the lifespan starts."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        store = Store.open(settings.db_url or settings.db_path, settings.synchronous)
        bus = EventBus(backlog=settings.event_backlog)
        bus.bind(asyncio.get_running_loop())
        stop_listening = store.listen(bus.publish)
        updates = UpdatePool().start()
        learner = Learner(
            store,
            publish=bus.publish,
            default_lease_seconds=settings.default_lease_seconds,
            max_trajectory_bytes=settings.max_trajectory_bytes,
            updates=updates,
        )
        writer = GroupWriter(store).start()
        app.state.store = store
        answers = Answers(store, learner.clock)
        app.state.service = Service(
            settings=settings, learner=learner, writer=writer, bus=bus, answers=answers
        )
        try:
            yield
        finally:
            stop_listening()
            writer.close()
            updates.close()
            store.close()

    app = LearnerApp(
        title="ephe-lab learner",
        version="0.1.0",
        summary="EM-based policy search (EPHE with an adaptive baseline) as a service",
        description=(
            "Create an experiment, lease θ samples, run episodes anywhere, post the returns; "
            "when an iteration's N returns are in, the distribution (η, σ) is updated with the "
            "experiment's method. With EPHE_TOKEN set, every /api call needs "
            "`Authorization: Bearer <token>`. Writes are JSON (`Content-Type: "
            "application/json`); see docs/api.md for the Host and Origin rules."
        ),
        lifespan=lifespan,
        generate_unique_id_function=operation_id,
        docs_url=None,
        redoc_url=None,
        # bodies over the limit are refused with 413 before anything parses them
        max_body_size=settings.max_body_bytes,
    )
    app.state.settings = settings
    app.state.auth_throttle = FailureThrottle(
        settings.auth_failure_burst, settings.auth_failures_per_s
    )
    add_error_handlers(app)
    # Added last = outermost: the door is checked before anything else runs.
    app.add_middleware(LastResort)
    app.add_middleware(Gate, settings=settings)

    add_routes(app)
    return app


def add_routes(app: LearnerApp) -> None:
    """/healthz, the /api routers (behind the token check) and the documentation; the hot
    routes also on the fast path (server.fast_path)."""

    @app.get("/healthz", tags=["health"])
    def healthz(request: Request) -> Health:
        """Answers while the service runs and its store is open; no token needed."""
        store: Store = request.app.state.store
        return Health(status="ok", schema_version=store.schema_version())

    hot: list[tuple[str, Endpoint]] = []
    # Each router hangs directly off the app (no /api router in between): every level of
    # nesting is matched anew on every request.
    for router in (
        experiments.router,
        lifecycle.router,
        export.router,
        samples.router,
        results.router,
        events.router,
        info.router,
        methods.router,
    ):
        app.include_router(
            router,
            prefix=API_PREFIX,
            dependencies=[Depends(require_token)],
            responses=errors(401, 422),
        )
        hot.extend(hot_routes(API_PREFIX, router.routes))
    app.hot_path = HotPath(app.state.settings, hot)
    serve_docs(app)
    body_models = (
        ExperimentCreate,
        LeaseCreate,
        LeaseRenewCreate,
        ResultCreate,
        ResultItemCreate,
        ResultBatchCreate,
        TelemetryCreate,
    )
    document(app, body_models)


def add_error_handlers(app: FastAPI) -> None:
    """Every error the service knows, as a JSON ``{"detail": ...}`` with its status."""

    @app.exception_handler(LearnerError)
    async def learner_error(request: Request, exc: LearnerError) -> ErrorResponse:
        return learner_answer(exc)

    @app.exception_handler(RequestValidationError)
    async def invalid_request(request: Request, exc: RequestValidationError) -> ErrorResponse:
        return ErrorResponse({"detail": validation_details(exc)}, status_code=422)

    @app.exception_handler(RecursionError)
    async def too_deep(request: Request, exc: RecursionError) -> ErrorResponse:
        return ErrorResponse({"detail": "the JSON body is nested too deeply"}, status_code=422)

    @app.exception_handler(StoreFault)
    async def store_fault(request: Request, exc: StoreFault) -> ErrorResponse:
        return store_answer(exc)
