"""The two ways a call of the learner's API fails: the server answered no, or nobody answered."""

from __future__ import annotations

from typing import Any

import httpx


class ServerError(Exception):
    """The server answered with an error: ``status`` and what it said.

    ``detail`` is the server's explanation in words (field errors of a 422 joined by "; "),
    ``body`` the JSON it answered, as it came. A 4xx is a refusal of this very request (repeating
    it cannot help); a 5xx a failure the client gave up retrying or could not safely retry.
    """

    def __init__(self, status: int, detail: str, *, body: Any = None, request: str = "") -> None:
        self.status = status
        self.detail = detail
        self.body = body
        self.request = request
        where = f" from {request}" if request else ""
        super().__init__(f"{status}{where}: {detail}")

    @property
    def refused(self) -> bool:
        """The request itself is wrong or conflicts with the record (4xx)."""
        return 400 <= self.status < 500


class ServerUnreachable(Exception):
    """No answer from the server within the retry budget (down, restarting, wrong URL), or a
    request that was not safe to repeat broke off without one."""


def unreachable(request: str, base_url: str, error: Exception) -> ServerUnreachable:
    """The :class:`ServerUnreachable` for a transport error of ``request``."""
    return ServerUnreachable(f"{request} at {base_url}: {type(error).__name__}: {error}")


def server_error(response: httpx.Response, request: str) -> ServerError:
    """The :class:`ServerError` for an error answer, its detail in words."""
    try:
        body: Any = response.json()
    except ValueError:
        return ServerError(response.status_code, response.text[:300], request=request)
    return ServerError(response.status_code, _detail(body), body=body, request=request)


def _detail(body: Any) -> str:
    if isinstance(body, dict) and "detail" in body:
        detail = body["detail"]
        if isinstance(detail, list):
            return "; ".join(_field_error(d) for d in detail)
        return str(detail)
    return str(body)[:300]


def _field_error(error: Any) -> str:
    if not isinstance(error, dict):
        return str(error)
    where = ".".join(str(p) for p in error.get("loc", ()) if p != "body")
    message = str(error.get("msg", error))
    return f"{where}: {message}" if where else message
