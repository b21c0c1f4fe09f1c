"""The live event stream: leases, results, updates and telemetry, fanned out to subscribers.

Events are kept in memory only (the store holds everything durable): a bounded backlog lets a
client that reconnects with ``Last-Event-ID`` catch up. Ids carry the process's boot stamp, so
a client that reconnects to a restarted server is told to re-read the state it shows instead
of silently missing what happened in between.

Fan-out costs the publisher one encoding per event and one append per interested subscriber:
each event's wire frame is built once, at publication, and shared by every stream; filters
are applied at delivery, so a subscriber is woken only for what it asked for, and once per
burst: it gathers for ``COALESCE_SECONDS`` and writes everything queued in one chunk.
Publishing never waits for a subscriber: one whose queue is full (a stalled or slow reader)
is dropped, and it catches up from the backlog when it reconnects with ``Last-Event-ID``.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import threading
import time
from collections import deque
from collections.abc import AsyncIterator, Collection
from dataclasses import dataclass, field
from typing import Any

#: the comment sent when a stream opens (the subscription is then registered) and when idle
OPENED = b": stream open\n\n"
KEEPALIVE = b": keep-alive\n\n"
KEEPALIVE_SECONDS = 15.0
#: how long a woken stream gathers events before it writes them: a stream writes at most
#: 1 / COALESCE_SECONDS times a second however fast events come, so the cost of 200 open
#: streams stays bounded (a write through the ASGI stack costs tens of µs of the web loop)
COALESCE_SECONDS = 0.05


@dataclass(frozen=True)
class Event:
    seq: int
    kind: str
    data: dict[str, Any]
    #: the event as the stream sends it (``event``, ``data``, ``id`` lines), built once
    frame: bytes = field(default=b"", compare=False, repr=False)

    def id(self, boot: str) -> str:
        return f"{boot}-{self.seq}"


def encode(event: Event, boot: str) -> bytes:
    data = json.dumps(event.data, allow_nan=False, separators=(",", ":"))
    text = f"event: {event.kind}\ndata: {data}\n"
    if event.seq:
        text += f"id: {event.id(boot)}\n"
    return (text + "\n").encode()


@dataclass(eq=False)  # compared (and hashed) by identity: one per stream
class Subscription:
    """One stream's bounded queue of frames and what it asked for."""

    experiment: int | None
    kinds: Collection[str] | None
    limit: int
    frames: deque[bytes] = field(default_factory=deque)
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    dropped: bool = False

    def wants(self, event: Event) -> bool:
        if event.kind == "reset":  # it concerns every stream, whatever it filters
            return True
        if self.kinds is not None and event.kind not in self.kinds:
            return False
        return self.experiment is None or event.data.get("experiment_id") == self.experiment

    def offer(self, frame: bytes) -> bool:
        """Queue a frame; False (and the subscription dropped) when the queue is full."""
        if len(self.frames) >= self.limit:
            self.dropped = True
            self.frames.clear()
            self.ready.set()
            return False
        self.frames.append(frame)
        if len(self.frames) == 1:
            self.ready.set()
        return True


class EventBus:
    """Thread-safe publishing onto one asyncio loop; each subscriber has a bounded queue.

    ``queue_size`` defaults to the backlog's length: a subscriber dropped for being that far
    behind can still catch up from the backlog when it reconnects.
    """

    def __init__(self, backlog: int = 2000, queue_size: int | None = None) -> None:
        self.boot = f"{int(time.time() * 1000):x}"
        self._backlog: deque[Event] = deque(maxlen=backlog)
        self._queue_size = backlog if queue_size is None else queue_size
        self._subscribers: set[Subscription] = set()
        self._seq = itertools.count(1)
        self._lock = threading.Lock()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._changed: dict[int, asyncio.Event] = {}
        self.dropped = 0

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop

    def publish(self, kind: str, data: dict[str, Any]) -> None:
        loop = self._loop
        if loop is None:
            return
        with self._lock:
            seq = next(self._seq)
        event = Event(seq, kind, data)
        event = Event(seq, kind, data, encode(event, self.boot))
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is loop:
            self._deliver(event)
        else:
            loop.call_soon_threadsafe(self._deliver, event)

    def _deliver(self, event: Event) -> None:
        self._backlog.append(event)
        for sub in list(self._subscribers):
            if sub.wants(event) and not sub.offer(event.frame):
                # A subscriber this far behind is dropped; it reconnects and catches up from
                # the backlog or the history, rather than holding the server's memory.
                self._subscribers.discard(sub)
                self.dropped += 1
        experiment_id = event.data.get("experiment_id")
        if event.kind == "reset":  # what changed is unknown: every long poll reads again
            everyone = list(self._changed.values())
            self._changed.clear()
            for each in everyone:
                each.set()
        elif event.kind in ("update", "experiment") and isinstance(experiment_id, int):
            waiter = self._changed.pop(experiment_id, None)
            if waiter is not None:
                waiter.set()

    def parse_last_id(self, last_event_id: str | None) -> tuple[bool, int]:
        """(same boot, last seq) of a client's ``Last-Event-ID``."""
        if not last_event_id:
            return True, 0
        boot, _, seq = last_event_id.partition("-")
        if boot != self.boot or not seq.isdigit():
            return False, 0
        return True, int(seq)

    async def stream(
        self,
        after: int | None,
        *,
        experiment: int | None = None,
        kinds: Collection[str] | None = None,
        reset: str | None = None,
    ) -> AsyncIterator[bytes]:
        """The wire frames of the events after seq ``after`` from the backlog (None: only new
        ones), then of live ones, as they come; first a ``reset`` event when ``reset`` says
        why. Ends when the subscriber falls too far behind (it then reconnects)."""
        sub = Subscription(experiment, kinds, self._queue_size)
        self._subscribers.add(sub)
        try:
            head = [OPENED]
            if reset is not None:
                head.append(encode(Event(0, "reset", {"reason": reset}), self.boot))
            head += self._catch_up(sub, after)
            yield b"".join(head)
            async for chunk in self._live(sub):
                yield chunk
        finally:
            self._subscribers.discard(sub)

    def _catch_up(self, sub: Subscription, after: int | None) -> list[bytes]:
        """Backlog frames after ``after``. Taken in the same step of the loop as the
        subscription, so the live queue starts exactly after them."""
        if after is None:
            return []
        backlog = list(self._backlog)
        frames = []
        if backlog and backlog[0].seq > after + 1:
            missed = Event(0, "reset", {"reason": "events were missed; re-read the state"})
            frames.append(encode(missed, self.boot))
        return frames + [e.frame for e in backlog if e.seq > after and sub.wants(e)]

    async def _live(self, sub: Subscription) -> AsyncIterator[bytes]:
        while True:
            try:
                async with asyncio.timeout(KEEPALIVE_SECONDS):
                    await sub.ready.wait()
            except TimeoutError:
                yield KEEPALIVE
                continue
            await asyncio.sleep(COALESCE_SECONDS)
            sub.ready.clear()
            if sub.dropped:
                return
            chunk = b"".join(sub.frames)
            sub.frames.clear()
            yield chunk

    async def wait_for_change(self, experiment_id: int, timeout: float) -> None:
        """Wait until the experiment starts a new iteration or changes status, or ``timeout``."""
        waiter = self._changed.get(experiment_id)
        if waiter is None:
            waiter = self._changed[experiment_id] = asyncio.Event()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(waiter.wait(), timeout)

    @property
    def subscriber_count(self) -> int:
        return len(self._subscribers)
