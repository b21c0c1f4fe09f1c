"""Service settings: built by the entry point from its command line (whose options read the
environment, server/cli.py), never at import."""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

LOOPBACK_NAMES = frozenset({"localhost", "ip6-localhost", "ip6-loopback"})
WILDCARD_HOSTS = frozenset({"0.0.0.0", "::", "[::]", ""})
#: a usable token: this many printable ASCII characters at least, none of them a space
TOKEN_MIN_LENGTH = 16
TOKEN_RULE = (
    f"a token is at least {TOKEN_MIN_LENGTH} printable ASCII characters without spaces, "
    "e.g. from `openssl rand -hex 16`"
)


def is_loopback(host: str) -> bool:
    """True when ``host`` only accepts connections from this machine."""
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class ExposureError(ValueError):
    """Raised when the service would accept connections from other machines without a token."""


class TokenError(ExposureError):
    """Raised for a token no client could send (blank, padded, non-ASCII, too short)."""


def token_problem(token: str) -> str | None:
    """What is wrong with ``token`` as a bearer credential, or None when it is usable."""
    if not token.isascii():
        return "it has characters outside ASCII, which an HTTP header cannot carry as typed"
    if token != token.strip():
        return "it starts or ends with whitespace, which clients strip before sending"
    if not token.isprintable() or " " in token:
        return "it contains spaces or control characters"
    if len(token) < TOKEN_MIN_LENGTH:
        return f"it is {len(token)} characters long, short enough to guess"
    return None


@dataclass(frozen=True)
class Settings:
    host: str = "127.0.0.1"
    port: int = 8000
    db_path: Path = Path("ephe.sqlite3")
    #: with a token set, every /api call needs ``Authorization: Bearer <token>``
    token: str | None = None
    #: Host names (besides loopback and ``host``) requests may carry; ``*`` accepts any, for a
    #: proxy in front that checks Host itself (DNS rebinding protection)
    allowed_hosts: tuple[str, ...] = ()
    #: Origins (``scheme://host[:port]``) besides the allowed hosts' that may send writes
    allowed_origins: tuple[str, ...] = ()
    #: a request's line and headers must arrive whole within this many seconds
    header_timeout_s: float = 10.0
    #: a request's body must arrive whole within this many seconds of its headers
    body_timeout_s: float = 60.0
    #: wrong tokens from one client address: this many are answered at once ...
    auth_failure_burst: int = 10
    #: ... then no more than this many per second (right tokens are never held back)
    auth_failures_per_s: float = 2.0
    #: a request body larger than this is refused with 413 before it is parsed
    max_body_bytes: int = 8 * 2**20
    #: a trajectory larger than this (as JSON) is refused with 413
    max_trajectory_bytes: int = 4 * 2**20
    #: lease time of experiments that do not set their own
    default_lease_seconds: float = 120.0
    #: SQLite's ``synchronous``: FULL survives power loss, NORMAL survives a process crash
    synchronous: Literal["FULL", "NORMAL"] = "FULL"
    #: how many events a reconnecting client can catch up on with ``Last-Event-ID``
    event_backlog: int = 2000

    def check_exposure(self) -> None:
        """Refuse a token nobody can use, and listening beyond loopback without a token."""
        if self.token is not None:
            problem = token_problem(self.token)
            if problem is not None:
                raise TokenError(f"refusing the token EPHE_TOKEN: {problem}; {TOKEN_RULE}.")
        if not is_loopback(self.host) and not self.token:
            raise ExposureError(
                f"refusing to listen on {self.host!r} without a token: any machine that can reach "
                "it could create experiments and send gains to the robots. Set EPHE_TOKEN (every "
                "/api call then needs 'Authorization: Bearer <token>') or bind to 127.0.0.1."
            )
