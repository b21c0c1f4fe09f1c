"""Idempotency keys: a request sent again is answered its first answer and makes nothing new.

Creating an experiment and leasing samples are not safe to repeat by themselves: a repeat
creates a second experiment or takes more samples. A client that lost the answer (the
connection broke after the server acted) cannot tell whether the server acted, so it sends
such requests with an ``Idempotency-Key`` header (the IETF draft "The Idempotency-Key HTTP
Header Field"), the same key on every retry of one call. The server keeps the first answer to
a key, in the same transaction as what the request made, so either both are on disk or
neither is; a repeat with the same key and the same request is answered that answer (same
status, same body) and does nothing; the same key with another request is refused (422).

Only answers that made something are kept (an experiment created, samples leased): a lease
answered "wait" or "stop", or a refusal, changed nothing, and its repeat is simply answered
anew. Records are kept :data:`KEEP_SECONDS` and then pruned.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import Header

from server.errors import Invalid
from server.store import IdempotencyRow, Store

#: how long a key's first answer is kept (a retry budget is seconds to minutes)
KEEP_SECONDS = 24 * 3600.0
#: expired records are pruned at most this often (one indexed DELETE)
PRUNE_EVERY_S = 60.0
MAX_KEY_CHARS = 255
#: the characters a key may hold: visible ASCII, no space
KEY_CHARS = r"[\x21-\x7e]"

IdempotencyKey = Annotated[
    str | None,
    Header(
        alias="Idempotency-Key",
        min_length=1,
        max_length=MAX_KEY_CHARS,
        pattern=f"^{KEY_CHARS}+$",
        description=(
            "a key unique to this call (e.g. a random UUID), the same on each of its retries: "
            "a repeat with the same key and body is answered the first answer and makes "
            "nothing new; the same key with another body is 422. Kept 24 h."
        ),
    ),
]


@dataclass(frozen=True)
class Answer:
    """An answer's status and JSON text. ``retry_after``: seconds a lease answered "wait" is
    told to wait (its Retry-After header); such an answer made nothing and is never kept."""

    status: int
    body: str
    retry_after: float | None = None


@dataclass(frozen=True)
class Keyed:
    """A request sent with an Idempotency-Key: the key, its route and its fingerprint."""

    key: str
    route: str
    fingerprint: str

    @classmethod
    def of(cls, key: str | None, route: str, body: Any) -> Keyed | None:
        """None without a key; ``body`` the validated body as plain data."""
        if key is None:
            return None
        text = json.dumps(body, sort_keys=True, separators=(",", ":"))
        digest = hashlib.sha256(f"{route}\n{text}".encode()).hexdigest()
        return cls(key, route, digest)


class Answers:
    """The first answers to keyed requests, in the store."""

    def __init__(self, store: Store, clock: Callable[[], float]) -> None:
        self.store = store
        self.clock = clock
        self._pruned_at = float("-inf")

    def once(self, keyed: Keyed | None, act: Callable[[], tuple[Answer, bool]]) -> Answer:
        """``act``'s answer, or the first answer to ``keyed``'s key if it has one.

        ``act`` does the request's work and says whether its answer is kept (it made
        something). Run it on the writer (:meth:`server.writer.GroupWriter.call`): there the
        whole call is one savepoint of one transaction, so the record and what ``act`` wrote
        commit together or not at all.
        """
        if keyed is None:
            return act()[0]
        now = self.clock()
        with self.store.write() as tx:
            first = tx.idempotent_answer(keyed.key, now - KEEP_SECONDS)
        if first is not None:
            if (first.route, first.fingerprint) != (keyed.route, keyed.fingerprint):
                raise Invalid(
                    f"the Idempotency-Key {keyed.key!r} was sent with another request "
                    f"({first.route}, another body) and is kept for it; send each new "
                    "request with a new key"
                )
            return Answer(first.status, first.answer)
        answer, keep = act()
        if keep:
            record = IdempotencyRow(
                keyed.key, keyed.route, keyed.fingerprint, answer.status, answer.body, now
            )
            with self.store.write() as tx:
                tx.record_answer(record)
                if now - self._pruned_at >= PRUNE_EVERY_S:
                    tx.prune_answers(now - KEEP_SECONDS)
                    self._pruned_at = now
        return answer
