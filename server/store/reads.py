"""Queries: every read of the service, on a read connection or inside a write transaction."""

from __future__ import annotations

import json
from typing import Any, Literal

from server.store.dialect import Dialect
from server.store.faults import Connection
from server.store.listing import ExperimentFilter
from server.store.lock_order import LockOrder
from server.store.rows import (
    EXPERIMENTS,
    IDEMPOTENCY,
    REJECTED,
    SAMPLES,
    UPDATES,
    ExperimentRow,
    IdempotencyRow,
    RejectedRow,
    SampleRow,
    Status,
    UpdateRow,
    loads_opt,
)


class Reader:
    """Queries; usable inside a write transaction (see :class:`Writer`) or on a read connection."""

    def __init__(
        self, conn: Connection, dialect: Dialect | None = None, locks: LockOrder | None = None
    ) -> None:
        self.conn = conn
        #: the lock clauses of the transaction (empty on SQLite)
        self._locks = locks or LockOrder(dialect, patient=True)
        self._skip_locked = "" if dialect is None else dialect.skip_locked()

    def store_id(self) -> str:
        row = self.conn.execute("SELECT value FROM store_info WHERE key = 'store_id'").fetchone()
        return str(row[0])

    def experiment(self, experiment_id: int) -> ExperimentRow | None:
        row = self.conn.execute(
            f"SELECT {EXPERIMENTS.select} FROM experiments WHERE id = ?", (experiment_id,)
        ).fetchone()
        return None if row is None else EXPERIMENTS.from_row(row)

    def lock_experiment(self, experiment_id: int) -> ExperimentRow | None:
        """The experiment's record, its row locked until the transaction ends where several
        servers write (PostgreSQL): whatever a write decides from it (the iteration, the
        status, whether a result completes the iteration) no other server changes meanwhile.
        On SQLite the write transaction already holds the whole file. The lock is taken in
        the order of :mod:`server.store.lock_order` (out of it, it fails rather than waits)."""
        row = self.conn.execute(
            f"SELECT {EXPERIMENTS.select} FROM experiments WHERE id = ?"
            + self._locks.experiment(experiment_id),
            (experiment_id,),
        ).fetchone()
        return None if row is None else EXPERIMENTS.from_row(row)

    def lock_sample(self, sample_id: int) -> SampleRow | None:
        """A sample read again under its experiment's lock, its row locked too where several
        servers write (another may have answered it meanwhile, or be leasing it again)."""
        row = self.conn.execute(
            f"SELECT {SAMPLES.select} FROM samples WHERE id = ?" + self._locks.sample(),
            (sample_id,),
        ).fetchone()
        return None if row is None else SAMPLES.from_row(row)

    @property
    def locks_rows(self) -> bool:
        return self._locks.row_locks

    def experiments(self, status: Status | None = None) -> list[ExperimentRow]:
        if status is None:
            rows = self.conn.execute(f"SELECT {EXPERIMENTS.select} FROM experiments ORDER BY id")
        else:
            rows = self.conn.execute(
                f"SELECT {EXPERIMENTS.select} FROM experiments WHERE status = ? ORDER BY id",
                (status,),
            )
        return [EXPERIMENTS.from_row(r) for r in rows]

    def experiment_page(
        self, where: ExperimentFilter, after: int = 0, limit: int = -1
    ) -> tuple[list[ExperimentRow], int]:
        """The experiments that pass ``where`` with id > ``after`` in id order, at most
        ``limit``; and how many pass in all."""
        condition, params = where.where()
        rows = self.conn.execute(
            f"SELECT {EXPERIMENTS.select} FROM experiments WHERE {condition} AND id > ? "
            f"ORDER BY id{_limit(limit)}",
            (*params, after),
        )
        page = [EXPERIMENTS.from_row(r) for r in rows]
        total = self.conn.execute(
            f"SELECT COUNT(*) FROM experiments WHERE {condition}", params
        ).fetchone()
        return page, int(total[0])

    def live_leases(self, experiment_id: int, now: float) -> list[tuple[str, int, float]]:
        """(agent, samples, latest expiry) of the leases of an experiment alive at ``now``."""
        rows = self.conn.execute(
            "SELECT lease_agent, COUNT(*), MAX(lease_expires_at) FROM samples "
            "WHERE experiment_id = ? AND return IS NULL AND lease_expires_at > ? "
            "GROUP BY lease_agent ORDER BY lease_agent",
            (experiment_id, now),
        )
        return [(str(r[0]), int(r[1]), float(r[2])) for r in rows]

    def export_samples(
        self, experiment_id: int, after: tuple[int, int], limit: int
    ) -> list[tuple[SampleRow, str | None, bool]]:
        """A page of an experiment's samples after (iteration, index) ``after``, in that
        order: each with its metrics' JSON text and whether it has a trajectory."""
        it, idx = after
        rows = self.conn.execute(
            f"SELECT {SAMPLES.select}, metrics, trajectory IS NOT NULL FROM samples "
            "WHERE experiment_id = ? AND (iteration > ? OR (iteration = ? AND idx > ?)) "
            f"ORDER BY iteration, idx{_limit(limit)}",
            (experiment_id, it, it, idx),
        )
        n = len(SAMPLES.columns)
        return [(SAMPLES.from_row(r[:n]), r[n], bool(r[n + 1])) for r in rows]

    def search_state(self, experiment_id: int) -> tuple[dict[str, Any], dict[str, Any]]:
        """The strategy's state and the experiment's random-stream state."""
        state, rng_state = self.search_state_text(experiment_id)
        return json.loads(state), json.loads(rng_state)

    def search_state_text(self, experiment_id: int) -> tuple[str, str]:
        """The same as stored, undecoded (the state is large for CMA-ES: 707 KiB at L = 256,
        whose decoding is left to the update's process)."""
        row = self.conn.execute(
            "SELECT state, rng_state FROM experiments WHERE id = ?", (experiment_id,)
        ).fetchone()
        return str(row[0]), str(row[1])

    def sample(self, sample_id: int) -> SampleRow | None:
        row = self.conn.execute(
            f"SELECT {SAMPLES.select} FROM samples WHERE id = ?", (sample_id,)
        ).fetchone()
        return None if row is None else SAMPLES.from_row(row)

    def samples(
        self, experiment_id: int, iteration: int, after: int = -1, limit: int = -1
    ) -> list[SampleRow]:
        """The samples of an iteration with index > ``after``, in order, at most ``limit``."""
        rows = self.conn.execute(
            f"SELECT {SAMPLES.select} FROM samples WHERE experiment_id = ? AND iteration = ? "
            f"AND idx > ? ORDER BY idx{_limit(limit)}",
            (experiment_id, iteration, after),
        )
        return [SAMPLES.from_row(r) for r in rows]

    def sample_details(self, sample_id: int) -> tuple[Any, Any, bool]:
        """(metrics, trajectory, has_trajectory) of one sample, decoded."""
        row = self.conn.execute(
            "SELECT metrics, trajectory FROM samples WHERE id = ?", (sample_id,)
        ).fetchone()
        if row is None:
            return None, None, False
        return loads_opt(row[0]), loads_opt(row[1]), row[1] is not None

    def trajectory_flags(
        self, experiment_id: int, iteration: int, after: int = -1, limit: int = -1
    ) -> dict[int, bool]:
        rows = self.conn.execute(
            "SELECT id, trajectory IS NOT NULL FROM samples "
            f"WHERE experiment_id = ? AND iteration = ? AND idx > ? ORDER BY idx{_limit(limit)}",
            (experiment_id, iteration, after),
        )
        return {r[0]: bool(r[1]) for r in rows}

    def trajectory_sample(
        self, experiment_id: int, iteration: int, which: Literal["best", "latest"]
    ) -> int | None:
        """Id of the best-return or the latest-answered sample of an iteration with a trajectory."""
        order = "return DESC, id" if which == "best" else "answered_at DESC, id DESC"
        row = self.conn.execute(
            "SELECT id FROM samples WHERE experiment_id = ? AND iteration = ? "
            f"AND trajectory IS NOT NULL AND return IS NOT NULL ORDER BY {order} LIMIT 1",
            (experiment_id, iteration),
        ).fetchone()
        return None if row is None else int(row[0])

    def latest_trajectory_iteration(self, experiment_id: int) -> int | None:
        row = self.conn.execute(
            "SELECT MAX(iteration) FROM samples WHERE experiment_id = ? "
            "AND trajectory IS NOT NULL AND return IS NOT NULL",
            (experiment_id,),
        ).fetchone()
        return None if row[0] is None else int(row[0])

    def answered_count(self, experiment_id: int, iteration: int) -> int:
        row = self.conn.execute(
            "SELECT COUNT(*) FROM samples WHERE experiment_id = ? AND iteration = ? "
            "AND return IS NOT NULL",
            (experiment_id, iteration),
        ).fetchone()
        return int(row[0])

    def progress(self, experiment_id: int, iteration: int, now: float) -> tuple[int, int, int]:
        """(answered, leased, free) samples of an iteration at time ``now``."""
        row = self.conn.execute(
            "SELECT "
            "COALESCE(SUM(CASE WHEN return IS NOT NULL THEN 1 ELSE 0 END), 0), "
            "COALESCE(SUM(CASE WHEN return IS NULL AND lease_expires_at > ? THEN 1 ELSE 0 END), "
            "0), "
            "COALESCE(SUM(CASE WHEN return IS NULL AND (lease_expires_at IS NULL "
            "OR lease_expires_at <= ?) THEN 1 ELSE 0 END), 0) "
            "FROM samples WHERE experiment_id = ? AND iteration = ?",
            (now, now, experiment_id, iteration),
        ).fetchone()
        return int(row[0]), int(row[1]), int(row[2])

    def agents(self, experiment_id: int, since: float) -> list[tuple[str, float, int]]:
        """(agent, last seen, answered) of the agents that leased or answered since ``since``."""
        rows = self.conn.execute(
            "SELECT name, MAX(seen), SUM(answered) FROM ("
            "  SELECT lease_agent AS name, leased_at AS seen, 0 AS answered FROM samples"
            "  WHERE experiment_id = ? AND lease_agent IS NOT NULL AND leased_at >= ?"
            "  UNION ALL"
            "  SELECT agent AS name, answered_at AS seen, 1 AS answered FROM samples"
            "  WHERE experiment_id = ? AND agent IS NOT NULL AND answered_at >= ?"
            ") AS seen_agents GROUP BY name ORDER BY name",
            (experiment_id, since, experiment_id, since),
        )
        return [(r[0], float(r[1]), int(r[2])) for r in rows]

    def earliest_lease_expiry(self, experiment_id: int, iteration: int, now: float) -> float | None:
        row = self.conn.execute(
            "SELECT MIN(lease_expires_at) FROM samples WHERE experiment_id = ? AND iteration = ? "
            "AND return IS NULL AND lease_expires_at > ?",
            (experiment_id, iteration, now),
        ).fetchone()
        return None if row[0] is None else float(row[0])

    def iteration_theta_texts(self, experiment_id: int, iteration: int) -> list[str]:
        """θ rows of an iteration, in sample order, as stored: each θ's JSON text (decoded
        where the update is computed)."""
        rows = self.conn.execute(
            "SELECT theta FROM samples WHERE experiment_id = ? AND iteration = ? ORDER BY idx",
            (experiment_id, iteration),
        )
        return [str(r[0]) for r in rows]

    def iteration_returns(self, experiment_id: int, iteration: int) -> list[float | None]:
        """Returns of an iteration, in sample order (None: not answered yet)."""
        rows = self.conn.execute(
            "SELECT return FROM samples WHERE experiment_id = ? AND iteration = ? ORDER BY idx",
            (experiment_id, iteration),
        )
        return [r[0] for r in rows]

    def updates(self, experiment_id: int, since: int = 0, limit: int = -1) -> list[UpdateRow]:
        rows = self.conn.execute(
            f"SELECT {UPDATES.select} FROM updates WHERE experiment_id = ? AND iteration >= ? "
            f"ORDER BY iteration{_limit(limit)}",
            (experiment_id, since),
        )
        return [UPDATES.from_row(r) for r in rows]

    def rejected(self, experiment_id: int, limit: int) -> list[RejectedRow]:
        rows = self.conn.execute(
            f"SELECT {REJECTED.select} FROM rejected_results WHERE experiment_id = ? "
            f"ORDER BY id DESC{_limit(limit)}",
            (experiment_id,),
        )
        return [REJECTED.from_row(r) for r in rows]

    def idempotent_answer(self, key: str, since: float) -> IdempotencyRow | None:
        """The answer recorded for ``key`` at ``since`` or later (older ones have expired)."""
        row = self.conn.execute(
            f"SELECT {IDEMPOTENCY.select} FROM idempotency WHERE key = ? AND created_at >= ?",
            (key, since),
        ).fetchone()
        return None if row is None else IDEMPOTENCY.from_row(row)

    def rejected_after(self, experiment_id: int, after: float) -> list[RejectedRow]:
        """The results refused in an experiment and received after ``after``, oldest first."""
        rows = self.conn.execute(
            f"SELECT {REJECTED.select} FROM rejected_results WHERE experiment_id = ? "
            "AND received_at > ? ORDER BY id",
            (experiment_id, after),
        )
        return [REJECTED.from_row(r) for r in rows]


def _limit(limit: int) -> str:
    """``LIMIT n``, or nothing for a negative ``limit`` (no bound, in both dialects)."""
    return "" if limit < 0 else f" LIMIT {int(limit)}"
