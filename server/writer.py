"""Group commit: one thread owns the write connection and commits many requests at once.

Every acknowledged result must be on disk (``synchronous=FULL``), and a disk sync costs far more
than the SQL of a lease or a result. So the web loop hands each write to this thread and awaits
it; the thread takes everything that queued up while the previous commit was syncing, runs each
as a savepoint of one transaction (a failing request rolls back alone), commits once, and only
then publishes their events and answers them all. If the commit fails, every request of the
group is answered with the error and none of its events is published. Under load many
requests share a sync; alone, a request waits for just its own.

On PostgreSQL a request may meet another replica's group holding a row it needs out of the
lock order (:mod:`server.store.lock_order`): its savepoint rolls back alone, it is not
answered, and once its group committed it runs again in a transaction of its own that waits
for its locks, up to :data:`ATTEMPTS` times in all; so it is answered once, and its events
published once, or it is answered with the fault (503) after the last attempt.
"""

from __future__ import annotations

import asyncio
import queue
import threading
from collections.abc import Callable
from typing import Any, TypeVar

from server.errors import LearnerError
from server.store import Store
from server.store.faults import Contended

T = TypeVar("T")

#: the most requests one commit answers, so one burst cannot delay the first of them unduly
MAX_BATCH = 256
#: how many times a request that met another replica's locks runs, in all
ATTEMPTS = 4

_Item = tuple[Callable[[], Any], asyncio.Future[Any], asyncio.AbstractEventLoop, bool]


class GroupWriter:
    def __init__(self, store: Store, max_batch: int = MAX_BATCH) -> None:
        self.store = store
        self.max_batch = max_batch
        self._queue: queue.SimpleQueue[_Item | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="ephe-writer", daemon=True)
        self.batches = 0
        self.requests = 0

    def start(self) -> GroupWriter:
        self._thread.start()
        return self

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join(30)

    async def call(self, fn: Callable[[], T], *, sync: bool = True) -> T:
        """Run ``fn`` (which uses ``store.write()``) in the next group; return once committed.

        ``sync=False`` for writes whose loss in a power cut costs nothing durable (a lease: its
        sample is handed out again); a group with any ``sync=True`` write is synced to disk.
        """
        loop = asyncio.get_running_loop()
        future: asyncio.Future[T] = loop.create_future()
        self._queue.put((fn, future, loop, sync))
        return await future

    def _run(self) -> None:
        while True:
            first = self._queue.get()
            if first is None:
                return
            batch = [first]
            stop = False
            while len(batch) < self.max_batch:
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    break
                if item is None:
                    stop = True
                    break
                batch.append(item)
            for item in self._commit(batch):
                self._again(item)
            if stop:
                return

    def _again(self, item: _Item) -> None:
        """Run a request that met another replica's locks again, alone, waiting for them."""
        for attempt in range(2, ATTEMPTS + 1):
            if not self._commit([item], patient=True, last=attempt == ATTEMPTS):
                return

    def _commit(
        self, batch: list[_Item], *, patient: bool = False, last: bool = False
    ) -> list[_Item]:
        """Run a batch as one group, then publish its events and answer it, in that order.
        Returns the requests that met another replica's locks (unless ``last``), unanswered."""
        outcomes: list[tuple[bool, Any] | None] = []
        hooks: list[Callable[[], None]] = []
        sync = any(item[3] for item in batch)
        try:
            with self.store.group(sync=sync, run_hooks=False, patient=patient) as hooks:
                outcomes = [_one_outcome(self.store, fn, last) for fn, _, _, _ in batch]
        except Exception as e:  # the commit itself failed: nobody's write is durable
            outcomes = [(False, e)] * len(batch)
            hooks = []  # the group dropped them too: nothing is published
        self.batches += 1
        self.requests += len(batch)
        # One wake-up of the loop per group, not one per request and event: it publishes
        # the group's events and then answers its requests.
        by_loop: dict[asyncio.AbstractEventLoop, list[tuple[Any, bool, Any]]] = {}
        again = []
        for item, outcome in zip(batch, outcomes, strict=True):
            if outcome is None:
                again.append(item)
                continue
            _, future, loop, _ = item
            by_loop.setdefault(loop, []).append((future, *outcome))
        for loop, answers in by_loop.items():
            loop.call_soon_threadsafe(_finish, list(hooks), answers)
            hooks = []
        return again


def _one_outcome(store: Store, fn: Callable[[], Any], last: bool) -> tuple[bool, Any] | None:
    """Run one request in its own savepoint and say how it ended: None if it met another
    replica's locks and is to run again (unless ``last``), with nothing of it written.

    A request that fails half-way (a full disk, a bug) leaves nothing of its writes; the
    learner's own refusals (:class:`LearnerError`) keep what it wrote, since it records a
    refused result on purpose before refusing it.
    """
    try:
        with store.savepoint():
            try:
                return True, fn()
            except LearnerError as refusal:
                return False, refusal
    except Contended as e:
        return (False, e) if last else None
    except Exception as e:  # answered to that request alone
        return False, e


def _finish(hooks: list[Callable[[], None]], answers: list[tuple[Any, bool, Any]]) -> None:
    for hook in hooks:
        hook()
    for future, ok, value in answers:
        _settle(future, ok, value)


def _settle(future: asyncio.Future[Any], ok: bool, value: Any) -> None:
    if future.cancelled():
        return
    if ok:
        future.set_result(value)
    else:
        future.set_exception(value)
