"""The answers to the learner's refusals and the store's faults, for every path a request takes.

FastAPI's exception handlers (``server.app``) and the hot routes' fast path
(``server.fast_path``) both answer with these, so a refusal reads the same whichever path
the request took.
"""

from __future__ import annotations

import json
from typing import Any

from fastapi.responses import JSONResponse

from server.errors import LearnerError, http_status
from server.store.faults import StoreFault, StoreFull

#: seconds a client is told to wait before retrying a write the store could not record
STORE_RETRY_S = "5"


class ErrorResponse(JSONResponse):
    """A JSON error whose text is ASCII-escaped: no string the client sent can fail to encode."""

    def render(self, content: Any) -> bytes:
        return json.dumps(content, separators=(",", ":")).encode()


def learner_answer(exc: LearnerError) -> ErrorResponse:
    """404, 409, 413 or 422 with the learner's own words."""
    return ErrorResponse({"detail": str(exc)}, status_code=http_status(exc))


def store_answer(exc: StoreFault) -> ErrorResponse:
    """507 Insufficient Storage for a full disk, 503 for any other failed commit. Both say
    nothing was recorded, and both pass once the disk is sound again."""
    status = 507 if isinstance(exc, StoreFull) else 503
    return ErrorResponse(
        {"detail": str(exc)}, status_code=status, headers={"Retry-After": STORE_RETRY_S}
    )


def known_answer(exc: Exception) -> ErrorResponse | None:
    """The answer to a learner's refusal or a store's fault; None for any other error."""
    if isinstance(exc, LearnerError):
        return learner_answer(exc)
    if isinstance(exc, StoreFault):
        return store_answer(exc)
    return None
