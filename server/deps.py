"""What the routes depend on, declared with ``Annotated``: the service and the token check.

One dependency hands a route the whole :class:`Service` (learner, group-commit writer, event
bus, settings): each dependency FastAPI resolves costs time on every request, and the hot paths
need three of the four. Dependencies are ``async`` although they await nothing: FastAPI runs a
plain ``def`` dependency in its thread pool, a thread hop per request.
"""

from __future__ import annotations

import asyncio
import secrets
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status

from server.events import EventBus
from server.idempotency import Answers
from server.learner import Learner
from server.settings import Settings
from server.throttle import FailureThrottle
from server.writer import GroupWriter


@dataclass(frozen=True)
class Service:
    """The running service, built by the app's lifespan."""

    settings: Settings
    learner: Learner
    writer: GroupWriter
    bus: EventBus
    #: the first answers to requests sent with an Idempotency-Key
    answers: Answers


async def get_service(request: Request) -> Service:
    service: Service = request.app.state.service
    return service


ServiceDep = Annotated[Service, Depends(get_service)]


def token_accepted(request: Request) -> bool:
    """No token is configured, or the request carries it."""
    token: str | None = request.app.state.settings.token
    if not token:
        return True
    header = request.headers.get("authorization", "")
    scheme, _, given = header.partition(" ")
    return scheme.lower() == "bearer" and secrets.compare_digest(
        given.strip().encode(), token.encode()
    )


async def require_token(request: Request) -> None:
    """With a token configured, every /api call must carry ``Authorization: Bearer <token>``.

    A wrong or missing token is answered 401 after the client's failure throttle allows it
    (``server.throttle``): a right token is checked first and never waits.
    """
    if token_accepted(request):
        return
    throttle: FailureThrottle = request.app.state.auth_throttle
    wait = throttle.delay(request.client.host if request.client else "")
    if wait > 0:
        await asyncio.sleep(wait)
    raise HTTPException(
        status.HTTP_401_UNAUTHORIZED,
        detail="this server needs 'Authorization: Bearer <token>' (its EPHE_TOKEN)",
        headers={"WWW-Authenticate": "Bearer"},
    )
