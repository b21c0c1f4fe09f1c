"""Statements that change the file; a :class:`Writer` is only handed out inside a transaction."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from server.store.dialect import Dialect
from server.store.faults import Connection
from server.store.lock_order import LockOrder
from server.store.notify import Notice, Publish
from server.store.reads import Reader
from server.store.rows import (
    EXPERIMENT_SPEC_COLUMNS,
    EXPERIMENTS,
    IDEMPOTENCY,
    REJECTED,
    SAMPLES,
    UPDATES,
    IdempotencyRow,
    SampleRow,
    Status,
    UpdateRow,
    dumps,
)


class Writer(Reader):
    """Writes of one transaction (see :meth:`server.store.Store.write`)."""

    def __init__(
        self,
        conn: Connection,
        hooks: list[Callable[[], None]],
        dialect: Dialect | None = None,
        locks: LockOrder | None = None,
    ) -> None:
        super().__init__(conn, dialect, locks)
        self._hooks = hooks

    def on_commit(self, hook: Callable[[], None]) -> None:
        """Run ``hook`` once this write is durable (not at all if it is rolled back)."""
        self._hooks.append(hook)

    def publish(self, kind: str, data: dict[str, Any], publish: Publish) -> None:
        """Publish an event with ``publish`` once this write is durable; where several
        servers share the database, they publish it too (:mod:`server.store.notify`)."""
        self._hooks.append(Notice(kind, data, publish))

    def insert_experiment(
        self,
        spec: Mapping[str, Any],
        *,
        state: dict[str, Any],
        rng_state: dict[str, Any],
        now: float,
    ) -> int:
        """A new running experiment at iteration 0. ``spec`` holds exactly the columns of
        :data:`~server.store.rows.EXPERIMENT_SPEC_COLUMNS`, decoded (lists, dicts)."""
        if set(spec) != set(EXPERIMENT_SPEC_COLUMNS):
            missing = sorted(set(EXPERIMENT_SPEC_COLUMNS) - set(spec))
            extra = sorted(set(spec) - set(EXPERIMENT_SPEC_COLUMNS))
            raise KeyError(f"experiment columns missing {missing}, unknown {extra}")
        values = {
            **spec,
            "status": "running",
            "iteration": 0,
            "state": state,
            "rng_state": rng_state,
            "created_at": now,
            "updated_at": now,
        }
        sql, params = EXPERIMENTS.insert(values)
        row = self.conn.execute(sql + " RETURNING id", params).fetchone()
        return int(row[0])

    def insert_samples(
        self, experiment_id: int, iteration: int, thetas: Sequence[Sequence[float] | str]
    ) -> None:
        """An iteration's samples; each θ a list of floats, or already its JSON text (an
        update's next samples are encoded in the update's process)."""
        self.conn.executemany(
            "INSERT INTO samples (experiment_id, iteration, idx, theta) VALUES (?, ?, ?, ?)",
            [
                (experiment_id, iteration, i, t if isinstance(t, str) else dumps(list(t)))
                for i, t in enumerate(thetas)
            ],
        )

    def save_search_state(
        self,
        experiment_id: int,
        *,
        iteration: int,
        status: Status,
        state: dict[str, Any] | str,
        rng_state: dict[str, Any],
        now: float,
    ) -> None:
        """``state`` as a dict, or already as its JSON text."""
        text = state if isinstance(state, str) else dumps(state)
        self.conn.execute(
            "UPDATE experiments SET iteration = ?, status = ?, state = ?, rng_state = ?, "
            "updated_at = ? WHERE id = ?",
            (iteration, status, text, dumps(rng_state), now, experiment_id),
        )

    def set_status(self, experiment_id: int, status: Status, now: float) -> None:
        self.conn.execute(
            "UPDATE experiments SET status = ?, updated_at = ? WHERE id = ?",
            (status, now, experiment_id),
        )

    def set_labels(self, experiment_id: int, labels: Mapping[str, Any], now: float) -> None:
        """Set some of ``name``, ``tags`` and ``note``."""
        unknown = set(labels) - {"name", "tags", "note"}
        if unknown:
            raise KeyError(f"not labels: {sorted(unknown)}")
        if not labels:
            return
        names = tuple(labels)
        assignments = ", ".join(f"{n} = ?" for n in names)
        self.conn.execute(
            f"UPDATE experiments SET {assignments}, updated_at = ? WHERE id = ?",
            (*(EXPERIMENTS.encode(n, labels[n]) for n in names), now, experiment_id),
        )

    def set_archived(self, experiment_id: int, archived_at: float | None, now: float) -> None:
        self.conn.execute(
            "UPDATE experiments SET archived_at = ?, updated_at = ? WHERE id = ?",
            (archived_at, now, experiment_id),
        )

    def delete_experiment(self, experiment_id: int) -> dict[str, int]:
        """Remove the experiment and every row of it; the rows removed per table."""
        removed: dict[str, int] = {}
        # children first: samples and updates reference the experiment (foreign keys are on)
        for table in ("rejected_results", "updates", "samples", "experiments"):
            key = "id" if table == "experiments" else "experiment_id"
            cur = self.conn.execute(f"DELETE FROM {table} WHERE {key} = ?", (experiment_id,))
            removed[table] = cur.rowcount
        return removed

    def lease(
        self,
        experiment_id: int,
        iteration: int,
        count: int,
        agent: str,
        now: float,
        expires_at: float,
    ) -> list[SampleRow]:
        """Lease up to ``count`` unanswered samples that are free (never or no longer leased).

        Where several servers write (PostgreSQL), the rows another server's open transaction
        is leasing or answering are skipped, never waited for nor handed out twice."""
        ids = [
            r[0]
            for r in self.conn.execute(
                "SELECT id FROM samples WHERE experiment_id = ? AND iteration = ? "
                "AND return IS NULL AND (lease_expires_at IS NULL OR lease_expires_at <= ?) "
                f"ORDER BY idx LIMIT ?{self._skip_locked}",
                (experiment_id, iteration, now, count),
            )
        ]
        if not ids:
            return []
        self.conn.executemany(
            "UPDATE samples SET lease_agent = ?, leased_at = ?, lease_expires_at = ?, "
            "lease_count = lease_count + 1 WHERE id = ?",
            [(agent, now, expires_at, i) for i in ids],
        )
        marks = ",".join("?" * len(ids))
        rows = self.conn.execute(
            f"SELECT {SAMPLES.select} FROM samples WHERE id IN ({marks}) ORDER BY idx", ids
        )
        return [SAMPLES.from_row(r) for r in rows]

    def extend_lease(self, sample_id: int, expires_at: float) -> None:
        self.conn.execute(
            "UPDATE samples SET lease_expires_at = ? WHERE id = ?", (expires_at, sample_id)
        )

    def answer(
        self,
        sample_id: int,
        *,
        ret: float,
        agent: str | None,
        metrics: Any,
        trajectory_json: str | None,
        now: float,
    ) -> None:
        self.conn.execute(
            "UPDATE samples SET return = ?, agent = ?, metrics = ?, trajectory = ?, "
            "answered_at = ? WHERE id = ?",
            (
                ret,
                agent,
                SAMPLES.encode("metrics", metrics),
                trajectory_json,
                now,
                sample_id,
            ),
        )

    def mark_completed_iteration(self, sample_id: int) -> None:
        self.conn.execute("UPDATE samples SET completed_iteration = 1 WHERE id = ?", (sample_id,))

    def insert_update(self, row: UpdateRow) -> None:
        self.conn.execute(*UPDATES.insert(UPDATES.values(row)))

    def reject(
        self,
        *,
        sample: SampleRow,
        agent: str | None,
        ret: float,
        reason: str,
        metrics: Any,
        now: float,
    ) -> None:
        values = {
            "sample_id": sample.id,
            "experiment_id": sample.experiment_id,
            "iteration": sample.iteration,
            "agent": agent,
            "return": ret,
            "reason": reason,
            "metrics": metrics,
            "received_at": now,
        }
        self.conn.execute(*REJECTED.insert(values))

    def record_answer(self, row: IdempotencyRow) -> None:
        """Keep the first answer to a keyed request; an expired record of its key is replaced."""
        self.conn.execute("DELETE FROM idempotency WHERE key = ?", (row.key,))
        self.conn.execute(*IDEMPOTENCY.insert(IDEMPOTENCY.values(row)))

    def prune_answers(self, before: float) -> int:
        """Forget the answers recorded before ``before``; how many were forgotten."""
        cur = self.conn.execute("DELETE FROM idempotency WHERE created_at < ?", (before,))
        return cur.rowcount
