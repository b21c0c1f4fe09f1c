"""The hot routes' plain requests, answered in front of Starlette's middleware and routing.

A lease and a result are most of what the server answers, and before their endpoint runs
each passed ten ASGI layers (FastAPI's and Starlette's error, telemetry, body-limit and
exit-stack middleware, the door, the last resort) and the routers' matching: profiled over
HTTP, that was more of the web loop's time than the endpoints themselves.

:class:`LearnerApp` is the FastAPI application with one step before all of that: a POST
whose path is one of the hot routes' (:class:`HotPath`, built from the routes that declare
fast arguments, ``server.hot_route``) and that the door would pass as it is (its Host, its
Origin and its JSON Content-Type, a Content-Length within the small-body limit, the right
token or none needed) is read, validated and answered here, by the same endpoint, with the
same checks. Anything else (a refusal of the door, a body to be refused, a bad token, an
id out of bounds) goes through the whole stack with its body replayed, so every refusal is
exactly FastAPI's. Errors of the endpoint are answered as FastAPI's handlers and the last
resort answer them (``server.error_answers``, ``server.last_resort``).
"""

from __future__ import annotations

import re
from collections.abc import Awaitable, Callable
from typing import Any

from fastapi import FastAPI, Request, Response
from starlette.routing import compile_path
from starlette.types import Message, Receive, Scope, Send

from server.bodies import OFFLOOP_BYTES
from server.deps import token_accepted
from server.error_answers import known_answer
from server.gate import HostRule, refusal
from server.last_resort import answer_failure
from server.settings import Settings

Endpoint = Callable[..., Awaitable[Response]]
ASGI = Callable[[Scope, Receive, Send], Awaitable[None]]


class HotPath:
    """The hot routes' paths and endpoints, and which requests may take the fast path."""

    def __init__(self, settings: Settings, routes: list[tuple[str, Endpoint]]) -> None:
        self.rule = HostRule(settings)
        # A body the fast path reads whole on the loop: small, as server.bodies parses inline
        self.max_body = min(settings.max_body_bytes, OFFLOOP_BYTES)
        self.routes = [(compile_path(path)[0], endpoint) for path, endpoint in routes]

    def find(self, scope: Scope) -> tuple[Endpoint, dict[str, str]] | None:
        """The endpoint and path parameters of a plain POST to a hot route, else None."""
        if scope["type"] != "http" or scope["method"] != "POST" or scope.get("root_path"):
            return None
        path = scope["path"]
        for regex, endpoint in self.routes:
            match: re.Match[str] | None = regex.match(path)
            if match is not None:
                return (endpoint, match.groupdict()) if self.plain(scope) else None
        return None

    def plain(self, scope: Scope) -> bool:
        """The door passes the request (server.gate) and its body is small and declared."""
        if refusal(scope, self.rule) is not None:
            return False
        length = None
        for name, value in scope["headers"]:
            if name == b"content-length":
                length = value
            elif name == b"transfer-encoding":
                return False
        return length is not None and length.isdigit() and int(length) <= self.max_body


class LearnerApp(FastAPI):
    """FastAPI with the hot routes' plain requests answered first (see the module)."""

    hot_path: HotPath | None = None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        found = None if self.hot_path is None else self.hot_path.find(scope)
        if found is None:
            await super().__call__(scope, receive, send)
            return
        await self._answer_hot(scope, receive, send, *found)

    async def _answer_hot(
        self,
        scope: Scope,
        receive: Receive,
        send: Send,
        endpoint: Endpoint,
        path_params: dict[str, str],
    ) -> None:
        body = await _read_body(receive)
        if body is None:  # the client went away before its request was whole
            return
        generic: ASGI = super().__call__
        scope["app"] = self
        scope["path_params"] = path_params
        request = Request(scope, _replay(body, receive))
        arguments = None
        if token_accepted(request):
            try:
                arguments = await endpoint.fast_args(request)  # type: ignore[attr-defined]
            except Exception:  # refused before anything was written: FastAPI's answer
                arguments = None
        if arguments is None:
            await generic(scope, _replay(body, receive), send)
            return
        try:
            response = await endpoint(**arguments)
        except Exception as exc:
            known = known_answer(exc)
            if known is None:
                await answer_failure(scope, send, exc)
                return
            response = known
        await response(scope, receive, send)


async def _read_body(receive: Receive) -> bytes | None:
    """The request's whole body, or None if the client disconnected first."""
    chunks = []
    while True:
        message = await receive()
        if message["type"] != "http.request":
            return None
        chunks.append(message.get("body", b""))
        if not message.get("more_body", False):
            return b"".join(chunks)


def _replay(body: bytes, receive: Receive) -> Receive:
    """A ``receive`` that yields ``body`` once, then what the connection says (a disconnect)."""
    sent = False

    async def replayed() -> Message:
        nonlocal sent
        if sent:
            return await receive()
        sent = True
        return {"type": "http.request", "body": body, "more_body": False}

    return replayed


def hot_routes(prefix: str, routes: list[Any]) -> list[tuple[str, Endpoint]]:
    """(full path, endpoint) of each POST route among ``routes`` that has fast arguments."""
    return [
        (prefix + route.path, route.endpoint)
        for route in routes
        if getattr(route.endpoint, "fast_args", None) is not None
        and getattr(route, "methods", None) == {"POST"}
    ]
