"""The hot routes' requests, handed to their endpoints without FastAPI's generic machinery.

A lease and a result are most of what the server answers. FastAPI resolves each request's
parameters with ``solve_dependencies``: for a lease the token check, the service, the body,
the path id and the Idempotency-Key header, each walked through generic code that inspects
its annotations on every request. Profiled in-process, that was about 40% of the loop's time
per lease + result round trip, more than the route's own work.

A :class:`HotRoute` is a FastAPI route like any other (its signature is what FastAPI
documents and validates), with one more function, its *fast arguments*: given the request,
they are the endpoint's arguments when the request is plain (a path id in digits within its
bounds, a well-formed header or none) or None. When None, the request takes FastAPI's own
path, so every refusal (the 422s and their messages) is FastAPI's as before; when not, the
token is checked by the same function and the body validated by the same code
(:func:`server.bodies.json_body`), so a plain request is judged exactly as it was.
"""

from __future__ import annotations

import re
from collections.abc import Awaitable, Callable, Coroutine
from typing import Any, TypeVar

from fastapi import Request, Response
from fastapi.routing import APIRoute

from server.deps import get_service, require_token
from server.fields import MAX_ID
from server.idempotency import KEY_CHARS, MAX_KEY_CHARS

FastArgs = Callable[[Request], Awaitable[dict[str, Any] | None]]
E = TypeVar("E", bound=Callable[..., Any])


def fast_args(parse: FastArgs) -> Callable[[E], E]:
    """Declare an endpoint's fast arguments (see the module's docstring)."""

    def mark(endpoint: E) -> E:
        endpoint.fast_args = parse  # type: ignore[attr-defined]
        return endpoint

    return mark


def plain_id(text: str) -> int | None:
    """A path id as FastAPI would accept it (decimal digits, 1 to MAX_ID), else None."""
    if not (text.isascii() and text.isdigit()) or len(text) > 19:
        return None
    value = int(text)
    return value if 1 <= value <= MAX_ID else None


_KEY = re.compile(f"{KEY_CHARS}{{1,{MAX_KEY_CHARS}}}")


def plain_key(request: Request) -> tuple[bool, str | None]:
    """(plain, key): the Idempotency-Key header if absent or well formed (else not plain)."""
    key = request.headers.get("idempotency-key")
    return key is None or _KEY.fullmatch(key) is not None, key


async def checked_arguments(
    request: Request, body: Callable[[Request], Awaitable[Any]], /, **plain: Any
) -> dict[str, Any]:
    """The endpoint's arguments once the token is checked: ``plain`` with the body (validated
    by ``body``, the route's own body dependency) and the service, as FastAPI would pass them."""
    await require_token(request)
    return {**plain, "body": await body(request), "service": await get_service(request)}


class HotRoute(APIRoute):
    """An APIRoute whose endpoint, if it declares fast arguments, gets plain requests with
    them directly and everything else through FastAPI."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        generic = super().get_route_handler()
        parse: FastArgs | None = getattr(self.endpoint, "fast_args", None)
        if parse is None:
            return generic
        endpoint = self.endpoint

        async def handler(request: Request) -> Response:
            arguments = await parse(request)
            if arguments is None:
                return await generic(request)
            response: Response = await endpoint(**arguments)
            return response

        return handler
