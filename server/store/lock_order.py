"""The order in which one transaction locks rows, so that server replicas never deadlock.

On PostgreSQL a group commit (:mod:`server.writer`) runs many requests in one transaction and
holds every row lock they took until it commits. Two replicas whose groups lock experiments
``1`` then ``2`` and ``2`` then ``1`` would wait for each other forever. So a transaction
waits for a lock only in one global order, and never waits out of it:

- an **experiment's row** (``SELECT … FOR UPDATE``, which every write that decides on an
  experiment takes first) is waited for only if its id is above every experiment id this
  transaction locked before; otherwise it is taken with ``NOWAIT``;
- a **sample's row** (a result or a lease renewal, under its experiment's lock) is taken with
  ``NOWAIT``: another replica holds it only while leasing it again (its lease expired), and
  a lease holds sample rows without its experiment's row, so no order covers that wait;
- a **lease** never waits (``SKIP LOCKED``).

Then a transaction waits only for an experiment's row above every experiment row it holds,
and nobody waits for a sample's row, so no cycle of waits can form (it would need a row above
itself). A lock taken with ``NOWAIT`` that another
transaction holds fails with SQLSTATE 55P03 (:class:`server.store.faults.Contended`): that
request's savepoint rolls back alone and the writer runs it again after its group committed,
in a transaction of its own that waits for every lock (``patient``; there it holds nothing
else, and PostgreSQL's deadlock detection still backs it up). Waits the order does not cover
(two replicas inserting the same ``Idempotency-Key`` at once; the delete of an experiment
whose samples another replica is leasing at that moment) end, if they close a cycle, in
PostgreSQL's deadlock detection, which is a :class:`~server.store.faults.Contended` fault
too, retried the same way.

On SQLite the write transaction holds the whole file and none of this applies (the dialect's
clauses are empty).
"""

from __future__ import annotations

from server.store.dialect import Dialect


class LockOrder:
    """The lock clauses of one write transaction, in the order above."""

    def __init__(self, dialect: Dialect | None, *, patient: bool = False) -> None:
        """``dialect`` None: a transaction that locks nothing (a read)."""
        #: whether rows are locked at all (PostgreSQL)
        self.row_locks = dialect is not None and dialect.row_locks
        self._for_update = "" if dialect is None else dialect.for_update()
        self._for_sample = "" if dialect is None else dialect.for_sample()
        self._nowait = "" if dialect is None else dialect.nowait()
        #: wait for every lock: a transaction that runs one request again, holding nothing
        self.patient = patient
        #: the highest experiment id this transaction has locked (ids start at 1)
        self.highest = 0

    def experiment(self, experiment_id: int) -> str:
        """What the ``SELECT`` of an experiment's row that the transaction decides on ends with."""
        waits = self.patient or experiment_id > self.highest
        self.highest = max(self.highest, experiment_id)
        return self._for_update + ("" if waits else self._nowait)

    def sample(self) -> str:
        """What the ``SELECT`` of a sample's row that the transaction will answer ends with."""
        return self._for_sample + ("" if self.patient else self._nowait)
