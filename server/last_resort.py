"""The last resort: an error no handler knew still gets a JSON 500 and the connection lives.

Starlette's outermost handler answers ``text/plain`` and re-raises, and uvicorn then closes the
connection under the client. This middleware sits inside it: it logs the error with its
traceback, answers ``{"detail": ...}`` with 500 and keeps the connection open for the next
request. An error after the answer has started cannot be answered; it is logged and re-raised.
"""

from __future__ import annotations

import logging

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from server.gate import send_json

log = logging.getLogger("ephe.server")


class LastResort:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False

        async def tracked(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, receive, tracked)
        except Exception as exc:
            if started:
                log.exception("unhandled error in %s %s", scope["method"], scope["path"])
                raise
            await answer_failure(scope, send, exc)


async def answer_failure(scope: Scope, send: Send, exc: Exception) -> None:
    """Log ``exc`` with its traceback and answer it with a JSON 500 (no answer started yet)."""
    log.error("unhandled error in %s %s", scope["method"], scope["path"], exc_info=exc)
    detail = f"the server failed on this request ({type(exc).__name__}); its log says why"
    await send_json(send, 500, {"detail": detail})
