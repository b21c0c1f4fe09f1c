"""The event stream across server replicas: PostgreSQL's LISTEN/NOTIFY.

A write's events (a lease, a result, an update, a status change) are published on its own
server once its transaction commits (:meth:`server.store.Writer.publish`). On PostgreSQL the
same events are also sent with ``pg_notify`` inside that transaction, which PostgreSQL delivers
to the other replicas only when, and only if, it commits (a rolled-back savepoint's
notifications are discarded with it). Each replica listens on :data:`CHANNEL` and publishes
what the others sent to its own subscribers, so a dashboard on replica A sees the results and
updates that replica B accepted, and an agent's long poll on A wakes when B starts the next
iteration.

What the other replicas send while a replica's listening link is down is lost to that link
(a notification reaches only the sessions listening when it commits). So when the link comes
back, the listener first listens again and then publishes a ``reset`` event (:data:`RESYNC`)
to its own subscribers: every stream re-reads the state from the store, which holds all of it,
and every long poll of that replica wakes and reads its experiment again.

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

#: what a replica's subscribers are told after its link to the others came back
RESYNC = {
    "reason": "this server's link to the other replicas' events was down and events may have "
    "been missed; re-read the state"
}
#: the first and the longest wait before listening again after the link failed
RECONNECT_S = (0.05, 2.0)
#: how long the listener waits for a notification before it checks whether to stop: what a
#: server's shutdown waits for it (ten wake-ups a second of an idle thread cost nothing)
POLL_S = 0.1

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
    """A thread that listens on :data:`CHANNEL` and publishes the other replicas' events;
    after its link failed, it listens again and publishes :data:`RESYNC` (a ``reset``)."""

    def __init__(
        self, url: str, origin: str, publish: Publish, connect: Callable[[], Any] | None = None
    ) -> None:
        """``connect``: opens the listening session (a psycopg connection in autocommit)."""
        self.url = url
        self.publish = publish
        self.joiner = Joiner(origin)
        #: the session's name in ``pg_stat_activity``, so an operator can tell it apart
        self.application_name = f"ephe-listen-{origin}"
        self._connect = connect or self._open
        self._stop = threading.Event()
        #: set once the first LISTEN is in place (tests wait for it instead of sleeping)
        self.listening = threading.Event()
        #: how many times the link came back after it failed
        self.reconnects = 0
        #: the server serves before the first LISTEN (it waited in vain): that LISTEN resets
        self.owed_reset = False
        self._thread = threading.Thread(target=self._run, name="ephe-listen", daemon=True)

    def _open(self) -> Any:
        import psycopg

        # TCP keep-alives: a link cut without a word (a dropped route) is noticed in about
        # a minute instead of never
        return psycopg.connect(
            self.url, autocommit=True, connect_timeout=10, application_name=self.application_name,
            keepalives=1, keepalives_idle=30, keepalives_interval=10, keepalives_count=3,
        )  # fmt: skip

    def start(self) -> Listener:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)

    def _run(self) -> None:
        import psycopg

        delay = RECONNECT_S[0]
        while not self._stop.is_set():
            try:
                with self._connect() as conn:
                    conn.execute(f"LISTEN {CHANNEL}")
                    if self.listening.is_set() or self.owed_reset:
                        # listening again first, then the reset: what commits from now on
                        # arrives, and what was missed before is in what the reset re-reads
                        self.reconnects += 1
                        self.publish("reset", dict(RESYNC))
                        log.warning("the event link to PostgreSQL is back; subscribers re-read")
                    self.listening.set()
                    delay = RECONNECT_S[0]
                    while not self._stop.is_set():
                        for note in conn.notifies(timeout=POLL_S):
                            self._deliver(note.payload)
            except psycopg.Error as e:
                log.warning("the event link to PostgreSQL failed (%s); reconnecting", e)
                self._stop.wait(delay)
                delay = min(2 * delay, RECONNECT_S[1])

    def _deliver(self, payload: str) -> None:
        try:
            events = self.joiner.add(payload)
        except (ValueError, TypeError) as e:
            log.warning("an event from another replica could not be read: %s", e)
            return
        for kind, data in events:
            self.publish(kind, data)
