"""The server's live event stream (``GET /api/events``, server-sent events), kept open.

The stream is read on its own thread. When it breaks (the server stops, restarts, the network
drops) it is opened again with exponential backoff, sending ``Last-Event-ID`` so the server
replays what was missed, or answers ``reset`` when it cannot (it restarted, or the gap is
longer than its backlog) and the dashboard re-reads its state from the REST routes.
"""

from __future__ import annotations

import contextlib
import json
import logging
import random
import socket
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import httpx

from ephe.client.errors import ServerError, ServerUnreachable
from ephe.client.learner import auth_headers
from ephe.contract import ServerEvent

log = logging.getLogger("ephe.client")


def parse_sse(lines: Iterable[str]) -> Iterator[ServerEvent]:
    """Server-sent events from the stream's lines (the WHATWG event-stream format: ``field:
    value`` lines, a blank line ends an event, ``:`` starts a comment such as a keep-alive)."""
    kind = "message"
    data: list[str] = []
    event_id: str | None = None
    for raw in lines:
        line = raw.rstrip("\r")
        if not line:
            if data:
                text = "\n".join(data)
                try:
                    payload = json.loads(text)
                except json.JSONDecodeError:
                    payload = {"text": text}
                yield ServerEvent(
                    kind, payload if isinstance(payload, dict) else {"value": payload}, event_id
                )
            kind, data, event_id = "message", [], None
            continue
        if line.startswith(":"):
            continue
        name, _, value = line.partition(":")
        value = value.removeprefix(" ")
        if name == "event":
            kind = value
        elif name == "data":
            data.append(value)
        elif name == "id" and "\0" not in value:
            event_id = value


@dataclass(frozen=True)
class Backoff:
    """Waits between reconnection attempts: doubling from ``first`` to ``cap``, with jitter so
    that many dashboards do not return to a restarted server in step."""

    first: float = 0.25
    cap: float = 5.0

    def delay(self, attempt: int, rng: random.Random) -> float:
        base = min(self.cap, self.first * 2.0 ** max(0, attempt))
        return base * rng.uniform(0.75, 1.0)


class EventStream:
    """Reads ``/api/events`` until :meth:`stop`; calls ``on_open`` after each (re)connection,
    ``on_event`` per event, ``on_down(error, retry_in)`` when the link breaks."""

    def __init__(
        self,
        base_url: str,
        *,
        token: str | None = None,
        on_open: Callable[[], None],
        on_event: Callable[[ServerEvent], None],
        on_down: Callable[[str, float], None],
        backoff: Backoff | None = None,
        read_timeout: float = 45.0,  # three of the server's 15 s keep-alives
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        self.url = base_url.rstrip("/") + "/api/events"
        self.headers = {"Accept": "text/event-stream", **auth_headers(token)}
        self.on_open = on_open
        self.on_event = on_event
        self.on_down = on_down
        self.backoff = backoff or Backoff()
        self.timeout = httpx.Timeout(5.0, read=read_timeout)
        self.transport = transport
        self.last_event_id: str | None = None
        self.connections = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._response: httpx.Response | None = None
        self._rng = random.Random()
        self._down_since: float | None = None  # monotonic time the link broke; None: up

    def stop(self) -> None:
        self._stop.set()
        with self._lock:
            response = self._response
        if response is not None:
            # Shutting the socket down breaks the reader's blocking read at once (closing the
            # response from another thread would wait for the server's next keep-alive).
            stream = response.extensions.get("network_stream")
            sock = stream.get_extra_info("socket") if stream is not None else None
            if isinstance(sock, socket.socket):
                with contextlib.suppress(OSError):
                    sock.shutdown(socket.SHUT_RDWR)

    @property
    def stopped(self) -> bool:
        return self._stop.is_set()

    def run(self) -> None:
        attempt = 0
        with httpx.Client(timeout=self.timeout, transport=self.transport) as http:
            while not self._stop.is_set():
                try:
                    opened = self._read(http)
                    reason = "the server closed the event stream"
                except (httpx.HTTPError, OSError) as e:
                    opened = False
                    reason = _describe(e)
                except Exception as e:
                    # A refusal, or catching up failed (the server went away mid-way): the
                    # stream is reopened and the catch-up done again.
                    opened = False
                    reason = _describe(e)
                if self._stop.is_set():
                    return
                attempt = 0 if opened else attempt + 1
                delay = self.backoff.delay(attempt, self._rng)
                # One WARNING per outage, when the link breaks (or the first attempt fails);
                # the attempts after it are INFO: an hour of a server down is not a page of
                # warnings.
                level = logging.INFO if self._down_since is not None else logging.WARNING
                if self._down_since is None:
                    self._down_since = time.monotonic()
                log.log(
                    level,
                    "the event stream %s is down (%s); reconnecting in %.1f s",
                    self.url,
                    reason,
                    delay,
                    extra={"url": self.url, "reason": reason},
                )
                self.on_down(reason, delay)
                self._stop.wait(delay)

    def _read(self, http: httpx.Client) -> bool:
        headers = dict(self.headers)
        if self.last_event_id:
            headers["Last-Event-ID"] = self.last_event_id
        opened = False
        with http.stream("GET", self.url, headers=headers) as response:
            with self._lock:
                self._response = response
            try:
                if response.status_code != 200:
                    response.read()
                    raise _Refused(f"the event stream answered {response.status_code}")
                opened = True
                self.connections += 1
                if self._down_since is not None:
                    log.info(
                        "the event stream %s is back after %.1f s",
                        self.url,
                        time.monotonic() - self._down_since,
                        extra={"url": self.url},
                    )
                    self._down_since = None
                self.on_open()
                for event in parse_sse(response.iter_lines()):
                    if event.id:
                        self.last_event_id = event.id
                    self.on_event(event)
                    if self._stop.is_set():
                        break
            finally:
                with self._lock:
                    self._response = None
        return opened


class _Refused(Exception):
    pass


def _describe(error: BaseException) -> str:
    if isinstance(error, _Refused | ServerError):
        return str(error)
    if isinstance(error, ServerUnreachable):
        return "cannot reach the server"
    if isinstance(error, httpx.ConnectError):
        return "cannot connect to the server"
    if isinstance(error, httpx.ReadTimeout):
        return "the event stream went silent"
    if isinstance(error, httpx.RemoteProtocolError):
        return "the server dropped the connection"
    if isinstance(error, httpx.HTTPError | OSError):
        return f"{type(error).__name__}: {error}"
    # Not the network: say so where the operator looks, with the traceback.
    log.error("the event stream failed: %s", error, exc_info=error)
    return str(error) or type(error).__name__
