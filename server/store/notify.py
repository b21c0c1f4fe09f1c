"""The event stream across server replicas: PostgreSQL's LISTEN/NOTIFY.

A write's events (a lease, a result, an update, a status change) are published on its own
server once its transaction commits (:meth:`server.store.Writer.publish`). On PostgreSQL the
same events are also sent with ``pg_notify`` inside that transaction, which PostgreSQL delivers
to the other replicas only when, and only if, it commits (a rolled-back savepoint's
notifications are discarded with it). Each replica listens on :data:`CHANNEL` and publishes
what the others sent to its own subscribers, so a dashboard on replica A sees the results and
updates that replica B accepted, and an agent's long poll on A wakes when B starts the next
iteration.

A notification's payload is at most 8,000 bytes; an update at dimension 256 is larger. So a
transaction's events are sent as one JSON text cut into numbered frames of
:data:`FRAME_CHARS`, which the listener joins again (the frames of one transaction arrive in
order; the key keeps two transactions' frames apart in any case).
"""

from __future__ import annotations

import itertools
import json
import logging
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from server.store.faults import Connection

CHANNEL = "ephe_events"
#: characters of JSON per frame (ASCII: one byte each), below PostgreSQL's 8,000-byte payload
FRAME_CHARS = 7000
#: frames of an incomplete message kept at most (a sender that died between frames cannot
#: happen, a NOTIFY is transactional, but memory stays bounded whatever arrives)
MAX_PENDING = 256

Publish = Callable[[str, dict[str, Any]], None]
log = logging.getLogger("ephe.events")


@dataclass(frozen=True)
class Notice:
    """An event to publish once its transaction is durable; a store's commit hook."""

    kind: str
    data: dict[str, Any]
    publish: Publish

    def __call__(self) -> None:
        self.publish(self.kind, self.data)


def frames(origin: str, key: int, notices: Sequence[Notice]) -> list[str]:
    """The payloads that carry ``notices``: ``origin key index count text``."""
    text = json.dumps([[n.kind, n.data] for n in notices], separators=(",", ":"))
    parts = [text[i : i + FRAME_CHARS] for i in range(0, len(text), FRAME_CHARS)] or [""]
    return [f"{origin} {key} {i} {len(parts)} {p}" for i, p in enumerate(parts)]


class Announcer:
    """Sends a transaction's events to the other replicas (inside the transaction)."""

    def __init__(self, origin: str) -> None:
        self.origin = origin
        self._keys = itertools.count(1)

    def send(self, conn: Connection, hooks: Sequence[Callable[[], None]]) -> None:
        notices = [h for h in hooks if isinstance(h, Notice)]
        if not notices:
            return
        payloads = frames(self.origin, next(self._keys), notices)
        calls = ", ".join("pg_notify(?, ?)" for _ in payloads)
        conn.execute(f"SELECT {calls}", [v for p in payloads for v in (CHANNEL, p)])


class Joiner:
    """Joins frames into the events they carry; drops what ``origin`` (this replica) sent."""

    def __init__(self, origin: str) -> None:
        self.origin = origin
        self._pending: dict[tuple[str, str], list[str]] = {}

    def add(self, payload: str) -> list[tuple[str, dict[str, Any]]]:
        origin, key, index, count, text = payload.split(" ", 4)
        if origin == self.origin:
            return []
        if count == "1":
            return _decode(text)
        parts = self._pending.setdefault((origin, key), [])
        if int(index) != len(parts):  # a gap: not ours to guess; drop the message
            self._pending.pop((origin, key), None)
            return []
        parts.append(text)
        if len(parts) < int(count):
            if len(self._pending) > MAX_PENDING:
                self._pending.clear()
            return []
        del self._pending[(origin, key)]
        return _decode("".join(parts))


def _decode(text: str) -> list[tuple[str, dict[str, Any]]]:
    return [(str(kind), dict(data)) for kind, data in json.loads(text)]


class Listener:
    """A thread that listens on :data:`CHANNEL` and publishes the other replicas' events."""

    def __init__(self, url: str, origin: str, publish: Publish) -> None:
        self.url = url
        self.publish = publish
        self.joiner = Joiner(origin)
        self._stop = threading.Event()
        #: set once the first LISTEN is in place (tests wait for it instead of sleeping)
        self.listening = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ephe-listen", daemon=True)

    def start(self) -> Listener:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)

    def _run(self) -> None:
        import psycopg

        while not self._stop.is_set():
            try:
                with psycopg.connect(self.url, autocommit=True, connect_timeout=10) as conn:
                    conn.execute(f"LISTEN {CHANNEL}")
                    self.listening.set()
                    while not self._stop.is_set():
                        for note in conn.notifies(timeout=0.5):
                            self._deliver(note.payload)
            except psycopg.Error as e:
                # What was sent while the link was down is not replayed: subscribers
                # re-read (the store holds everything); say so and reconnect.
                log.warning("the event link to PostgreSQL failed (%s); reconnecting", e)
                self._stop.wait(1.0)

    def _deliver(self, payload: str) -> None:
        try:
            events = self.joiner.add(payload)
        except (ValueError, TypeError) as e:
            log.warning("an event from another replica could not be read: %s", e)
            return
        for kind, data in events:
            self.publish(kind, data)
