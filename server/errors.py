"""What can go wrong in the learner, in its own words; the HTTP layer maps each to a status."""

from __future__ import annotations


class LearnerError(Exception):
    """Base class; ``str(error)`` is the message the client sees."""


class NotFound(LearnerError):
    """An unknown experiment or sample id (404)."""


class Conflict(LearnerError):
    """The request contradicts what is already on record (409)."""


class Invalid(LearnerError):
    """Well-formed input the learner cannot use (422)."""


class TooLarge(LearnerError):
    """A part of the request exceeds a stated limit (413)."""


def http_status(error: LearnerError) -> int:
    """The HTTP status that answers ``error``."""
    for kind, status in ((NotFound, 404), (Conflict, 409), (Invalid, 422), (TooLarge, 413)):
        if isinstance(error, kind):
            return status
    return 400
