"""The learner service: experiments, leases, results and updates. It knows nothing of HTTP.

Every state change is one transaction of :class:`~server.store.Store`: an accepted result, and
the update it completes, and the samples of the next iteration are committed together, so a crash
at any moment leaves either all of it or none of it. Samples are drawn when their iteration
starts and stored with the random stream's state, so a restart continues the same iteration with
the same η, σ and random stream, and a seeded experiment hands out the same θ sequence.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import fields
from typing import TYPE_CHECKING, Any, Literal

from server.creation import Start, draw_start, strategy_of
from server.errors import Conflict, Invalid, LearnerError, TooLarge
from server.iteration import (
    PreparedUpdate,
    UpdateInputs,
    UpdateNeeded,
    complete_iteration,
)
from server.reading import (
    Reading,
    experiment_view,
    require_experiment,
    require_locked_sample,
)
from server.records import (
    AgentActivity,
    ExperimentSpec,
    ExperimentView,
    Lease,
    Progress,
    ResultIn,
    ResultOutcome,
)
from server.refusal import refusal
from server.store import (
    ExperimentRow,
    Reader,
    SampleRow,
    Status,
    Store,
    Writer,
)
from server.strategies.base import Strategy

if TYPE_CHECKING:
    from server.posting import UpdatePool

__all__ = [
    "AgentActivity",
    "ExperimentSpec",
    "ExperimentView",
    "Learner",
    "Lease",
    "Progress",
    "ResultIn",
    "ResultOutcome",
]

Publish = Callable[[str, dict[str, Any]], None]

#: the longest an agent is told to wait before asking again
MAX_RETRY_AFTER = 5.0


_TARGET: dict[str, Status] = {"pause": "paused", "resume": "running", "stop": "finished"}


def _no_publish(kind: str, data: dict[str, Any]) -> None:
    return None


class Learner(Reading):
    def __init__(
        self,
        store: Store,
        *,
        clock: Callable[[], float] = time.time,
        publish: Publish = _no_publish,
        default_lease_seconds: float = 120.0,
        max_trajectory_bytes: int = 4 * 2**20,
        updates: UpdatePool | None = None,
    ) -> None:
        """``updates``: where :mod:`server.posting` computes updates (None: on the writer)."""
        self.store = store
        self.clock = clock
        self.publish = publish
        self.default_lease_seconds = default_lease_seconds
        self.max_trajectory_bytes = max_trajectory_bytes
        self.updates = updates

    # -- experiments ---------------------------------------------------------------------

    def create_experiment(self, spec: ExperimentSpec, start: Start | None = None) -> ExperimentView:
        """Create the experiment from its ``start`` (:func:`server.creation.draw_start`, drawn
        off the writer by the route; drawn here when None)."""
        start = start if start is not None else draw_start(spec)
        now = self.clock()
        columns = {
            **{f.name: getattr(spec, f.name) for f in fields(spec)},
            "options": start.options.to_json(),
            "seed": start.seed,
            "bounds": None if spec.bounds is None else spec.bounds.to_json(),
            "lease_seconds": spec.lease_seconds or self.default_lease_seconds,
        }
        with self.store.write() as tx:
            experiment_id = tx.insert_experiment(
                columns, state=start.state_json, rng_state=start.rng_state, now=now
            )
            tx.insert_samples(experiment_id, 0, start.theta_texts)
            view = self._view(tx, experiment_id)
            self._publish(tx, "experiment", {"experiment_id": experiment_id, "change": "created"})
        return view

    def require_experiment(self, experiment_id: int) -> ExperimentRow:
        with self.store.read() as r:
            return require_experiment(r, experiment_id)

    def experiment(self, experiment_id: int) -> ExperimentView:
        with self.store.read() as r:
            return self._view(r, experiment_id)

    def set_status(
        self, experiment_id: int, action: Literal["pause", "resume", "stop"]
    ) -> ExperimentView:
        now = self.clock()
        with self.store.write() as tx:
            row = require_experiment(tx, experiment_id, lock=True)
            if row.status == "finished":
                if action == "stop":
                    return self._view(tx, experiment_id, row)
                raise Conflict(f"experiment {experiment_id} is finished; it cannot be {action}d")
            target = _TARGET[action]
            tx.set_status(experiment_id, target, now)
            view = self._view(tx, experiment_id)
            self._publish(
                tx,
                "experiment",
                {"experiment_id": experiment_id, "change": action, "status": target},
            )
        return view

    # -- samples -------------------------------------------------------------------------

    def lease(self, experiment_id: int, count: int, agent: str) -> Lease:
        now = self.clock()
        with self.store.write() as tx:
            row = require_experiment(tx, experiment_id)
            if row.status == "finished" or row.archived_at is not None:
                # an archived experiment hands out nothing: its agents stop as if finished
                return Lease(experiment_id, row.iteration, row.status, (), "stop", None)
            if row.status == "paused":
                return Lease(experiment_id, row.iteration, row.status, (), "wait", MAX_RETRY_AFTER)
            leased = tx.lease(
                experiment_id, row.iteration, count, agent, now, now + row.lease_seconds
            )
            if not leased:
                # Everything is out with other agents: come back when the first lease could
                # expire, or sooner, since the iteration may complete before that.
                expiry = tx.earliest_lease_expiry(experiment_id, row.iteration, now)
                wait = MAX_RETRY_AFTER if expiry is None else min(MAX_RETRY_AFTER, expiry - now)
                return Lease(experiment_id, row.iteration, row.status, (), "wait", max(wait, 0.05))
            self._publish(
                tx,
                "lease",
                {
                    "experiment_id": experiment_id,
                    "iteration": row.iteration,
                    "agent": agent,
                    "sample_ids": [s.id for s in leased],
                },
            )
        return Lease(experiment_id, row.iteration, row.status, tuple(leased), "work", None)

    def extend_lease(self, sample_id: int, agent: str) -> SampleRow:
        """Keep a lease alive for a long episode; only the agent holding it may extend it."""
        now = self.clock()
        with self.store.write() as tx:
            sample, row = require_locked_sample(tx, sample_id)
            if sample.ret is not None:
                raise Conflict(f"sample {sample_id} is already answered")
            if sample.iteration != row.iteration or row.status == "finished":
                raise Conflict(f"sample {sample_id} belongs to an iteration that is over")
            holder_expired = sample.lease_expires_at is None or sample.lease_expires_at <= now
            if sample.lease_agent != agent and not holder_expired:
                raise Conflict(f"sample {sample_id} is leased to {sample.lease_agent!r}")
            tx.extend_lease(sample_id, now + row.lease_seconds)
            refreshed = tx.sample(sample_id)
        assert refreshed is not None
        return refreshed

    def post_result(
        self,
        sample_id: int,
        result: ResultIn,
        *,
        prepared: Mapping[int, PreparedUpdate] | None = None,
        defer: bool = False,
    ) -> ResultOutcome:
        """Judge and record a result. With ``defer``, a result that completes its iteration
        and has no update in ``prepared`` (by sample id) raises :class:`UpdateNeeded` before
        writing anything: its update is then computed off the writer (:meth:`prepare`), so a
        long update never holds up the leases and results of other experiments."""
        if not math.isfinite(result.ret):
            raise Invalid(f"the return must be a finite number, got {result.ret!r}")
        if result.store_id is not None and result.store_id != self.store.store_id:
            # Not recorded: the sample id means nothing in this store.
            raise Conflict(
                f"the result names store {result.store_id!r}, but this server's store is "
                f"{self.store.store_id!r}: it was leased from another database (a replaced or "
                "another lab's file); keep it where it came from, it is not used here"
            )
        trajectory_json = self._trajectory_json(result)
        now = self.clock()
        with self.store.write() as tx:
            sample, row = require_locked_sample(tx, sample_id)
            strategy = strategy_of(row.method)
            error = refusal(sample, row, strategy, result)
            if error is None and sample.ret is not None:
                # The same post twice is counted once and answered the same.
                return ResultOutcome(
                    sample.id,
                    sample.experiment_id,
                    sample.iteration,
                    sample.ret,
                    sample.completed_iteration,
                )
            if error is not None:
                # Refused results are kept on record (the commit below), never used.
                tx.reject(
                    sample=sample,
                    agent=result.agent,
                    ret=result.ret,
                    reason=str(error),
                    metrics=result.metrics,
                    now=now,
                )
            else:
                ready = None if prepared is None else prepared.get(sample_id)
                if defer and ready is None:
                    self._check_completes(tx, sample, row, result.ret)
                completed = self._accept(
                    tx, sample, row, strategy, result, trajectory_json, now, ready
                )
        if error is not None:
            raise error
        return ResultOutcome(
            sample_id, sample.experiment_id, sample.iteration, result.ret, completed
        )

    @staticmethod
    def _check_completes(tx: Writer, sample: SampleRow, row: ExperimentRow, ret: float) -> None:
        """Raise UpdateNeeded if the return ``ret`` of ``sample`` completes its iteration."""
        if tx.answered_count(row.id, sample.iteration) + 1 < row.n_per_iteration:
            return
        returns = tx.iteration_returns(row.id, sample.iteration)
        returns[sample.idx] = ret
        if all(r is not None for r in returns):
            full = [float(r) for r in returns if r is not None]
            raise UpdateNeeded(sample.id, UpdateInputs.read(tx, row, full))

    def _trajectory_json(self, result: ResultIn) -> str | None:
        if result.trajectory is None:
            return None
        text = json.dumps(result.trajectory, allow_nan=False, separators=(",", ":"))
        if len(text) > self.max_trajectory_bytes:
            raise TooLarge(
                f"the trajectory is {len(text)} bytes as JSON; the limit is "
                f"{self.max_trajectory_bytes} bytes: decimate it"
            )
        return text

    def _accept(
        self,
        tx: Writer,
        sample: SampleRow,
        row: ExperimentRow,
        strategy: Strategy[Any],
        result: ResultIn,
        trajectory_json: str | None,
        now: float,
        ready: PreparedUpdate | None = None,
    ) -> bool:
        """Record a usable result; when it is the iteration's last, update and start the next
        iteration in the same transaction. True when it completed its iteration."""
        agent = result.agent or sample.lease_agent
        tx.answer(
            sample.id,
            ret=result.ret,
            agent=agent,
            metrics=None if result.metrics is None else dict(result.metrics),
            trajectory_json=trajectory_json,
            now=now,
        )
        answered = tx.answered_count(row.id, sample.iteration)
        event = {
            "experiment_id": row.id,
            "iteration": sample.iteration,
            "sample_id": sample.id,
            "index": sample.idx,
            "agent": agent,
            "return": result.ret,
            "answered": answered,
            "n_per_iteration": row.n_per_iteration,
            "has_trajectory": trajectory_json is not None,
        }
        self._publish(tx, "result", event)
        completed = answered == row.n_per_iteration
        if completed:
            tx.mark_completed_iteration(sample.id)
            try:
                update = complete_iteration(tx, row, strategy, now, ready)
            except ValueError as e:  # the transaction rolls back: nothing accepted
                raise Invalid(
                    f"the update of iteration {row.iteration} cannot be computed with this "
                    f"result, which is not accepted: {e}"
                ) from None
            self._publish(tx, "update", {"experiment_id": row.id, "update": update})
        return completed

    def post_results(
        self,
        results: Sequence[tuple[int, ResultIn]],
        *,
        prepared: Mapping[int, PreparedUpdate] | None = None,
        defer: bool = False,
    ) -> list[ResultOutcome | LearnerError]:
        """Many results at once, each judged and recorded as if posted alone.

        Each is its own transaction (inside a group commit, its own savepoint): one refused
        result never undoes another. ``prepared`` and ``defer`` as for :meth:`post_result`
        (an UpdateNeeded ends the call; the writer then rolls back the whole request).
        """
        outcomes: list[ResultOutcome | LearnerError] = []
        for sample_id, result in results:
            try:
                outcomes.append(self.post_result(sample_id, result, prepared=prepared, defer=defer))
            except LearnerError as e:
                outcomes.append(e)
        return outcomes

    # -- helpers ---------------------------------------------------------------------------

    def _publish(self, tx: Writer, kind: str, data: dict[str, Any]) -> None:
        """Publish an event once the write that made it is durable, never before."""
        tx.publish(kind, data, self.publish)

    def _view(
        self, r: Reader, experiment_id: int, row: ExperimentRow | None = None
    ) -> ExperimentView:
        return experiment_view(r, experiment_id, self.clock(), row)
