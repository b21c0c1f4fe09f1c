"""The one Python client of the learner's HTTP API (httpx).

``LearnerClient`` has a method per route and answers with the wire types of
:mod:`ephe.contract`; ``EventStream`` keeps ``GET /api/events`` open. Failures are
:class:`ServerError` (the server answered an error: ``status``, ``detail``) or
:class:`ServerUnreachable`; :class:`RetryPolicy` says which calls are repeated and for how long.
:func:`optimize` runs the learner on a Python function (``ephe.client.optimize``).
"""

from ephe.client.errors import ServerError, ServerUnreachable
from ephe.client.events import Backoff, EventStream, parse_sse
from ephe.client.learner import LearnerClient, auth_headers, result_body
from ephe.client.local_server import LocalServer, ServerExtraMissing
from ephe.client.optimize import OptimizeResult, optimize
from ephe.client.retry import NO_RETRY, RetryPolicy, Safety

__all__ = [
    "NO_RETRY",
    "Backoff",
    "EventStream",
    "LearnerClient",
    "LocalServer",
    "OptimizeResult",
    "RetryPolicy",
    "Safety",
    "ServerError",
    "ServerExtraMissing",
    "ServerUnreachable",
    "auth_headers",
    "optimize",
    "parse_sse",
    "result_body",
]
