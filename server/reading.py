"""The learner's queries: history, samples, trajectories and refused results, on a read
connection (WAL lets them run beside the writer)."""

from __future__ import annotations

from typing import Any, Literal

from server.errors import NotFound
from server.records import AgentActivity, ExperimentView, Progress
from server.store import ExperimentRow, Reader, RejectedRow, SampleRow, Store, UpdateRow

#: how far back "agents at work" looks
AGENT_WINDOW_SECONDS = 600.0


def require_experiment(r: Reader, experiment_id: int, *, lock: bool = False) -> ExperimentRow:
    """The experiment, or NotFound; with ``lock``, its row locked for the transaction."""
    row = r.lock_experiment(experiment_id) if lock else r.experiment(experiment_id)
    if row is None:
        raise NotFound(f"no experiment with id {experiment_id}")
    return row


def require_sample(r: Reader, sample_id: int) -> SampleRow:
    sample = r.sample(sample_id)
    if sample is None:
        raise NotFound(f"no sample with id {sample_id}")
    return sample


def require_locked_sample(r: Reader, sample_id: int) -> tuple[SampleRow, ExperimentRow]:
    """A sample and its experiment, the experiment's row locked (see
    :meth:`~server.store.Reader.lock_experiment`) and the sample read again under the lock
    where another server may have answered it meanwhile (PostgreSQL)."""
    sample = require_sample(r, sample_id)
    row = require_experiment(r, sample.experiment_id, lock=True)
    if r.locks_rows:
        locked = r.lock_sample(sample_id)
        if locked is None:  # deleted by another server meanwhile
            raise NotFound(f"no sample with id {sample_id}")
        sample = locked
    return sample, row


def experiment_view(
    r: Reader, experiment_id: int, now: float, row: ExperimentRow | None = None
) -> ExperimentView:
    """An experiment as clients see it at ``now``: its row, η and σ now, the current
    iteration's progress and the agents seen lately."""
    row = require_experiment(r, experiment_id) if row is None else row
    state_json, _ = r.search_state(experiment_id)
    answered, leased, free = r.progress(experiment_id, row.iteration, now)
    agents = tuple(
        AgentActivity(name, seen, n)
        for name, seen, n in r.agents(experiment_id, now - AGENT_WINDOW_SECONDS)
    )
    return ExperimentView(
        row=row,
        eta=tuple(state_json["eta"]),
        sigma=tuple(state_json["sigma"]),
        progress=Progress(answered, leased, free),
        agents=agents,
    )


class Reading:
    """The read side of :class:`server.learner.Learner`."""

    store: Store

    def history(self, experiment_id: int, since: int = 0) -> list[UpdateRow]:
        with self.store.read() as r:
            require_experiment(r, experiment_id)
            return r.updates(experiment_id, since)

    def samples(
        self, experiment_id: int, iteration: int | None, after: int = -1, limit: int = -1
    ) -> tuple[int, list[SampleRow], dict[int, bool]]:
        """An iteration's samples with index > ``after`` (at most ``limit``), and which of them
        have a trajectory."""
        with self.store.read() as r:
            row = require_experiment(r, experiment_id)
            it = row.iteration if iteration is None else iteration
            return (
                it,
                r.samples(experiment_id, it, after, limit),
                r.trajectory_flags(experiment_id, it, after, limit),
            )

    def sample(self, sample_id: int) -> tuple[SampleRow, Any, Any]:
        with self.store.read() as r:
            sample = require_sample(r, sample_id)
            metrics, trajectory, _ = r.sample_details(sample_id)
            return sample, metrics, trajectory

    def trajectory(
        self, experiment_id: int, iteration: int | None, which: Literal["best", "latest"]
    ) -> tuple[SampleRow, Any]:
        with self.store.read() as r:
            require_experiment(r, experiment_id)
            it = r.latest_trajectory_iteration(experiment_id) if iteration is None else iteration
            sample_id = None if it is None else r.trajectory_sample(experiment_id, it, which)
            if sample_id is None:
                where = "any iteration" if iteration is None else f"iteration {iteration}"
                raise NotFound(f"experiment {experiment_id} has no trajectory for {where} yet")
            sample = require_sample(r, sample_id)
            _, trajectory, _ = r.sample_details(sample_id)
            return sample, trajectory

    def rejected(self, experiment_id: int, limit: int = 100) -> list[RejectedRow]:
        with self.store.read() as r:
            require_experiment(r, experiment_id)
            return r.rejected(experiment_id, limit)
