"""An experiment's life beside its learning: its labels, the list and its pages, archiving and
deletion. It knows nothing of HTTP; each change is one transaction of the learner's store and
its event is published after that commits.

- **Archive** hides an experiment from the default list and hands out no more leases (a lease
  is answered ``next: "stop"``, so its agents stop as if it were finished), but its status is
  kept and the results of leases already out are still accepted and used, since an episode
  already run is worth keeping. **Unarchive** gives it back as it was.
- **Delete** removes the experiment and every row of it in one transaction. While agents hold
  live leases it is refused (naming them) unless forced; a result posted afterwards for one of
  its samples is answered 404 (no such sample).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from server.errors import Conflict
from server.learner import Learner
from server.reading import experiment_view, require_experiment
from server.records import ExperimentView
from server.store import Writer
from server.store.listing import ExperimentFilter

__all__ = ["Deletion", "ExperimentFilter", "ExperimentPage", "Lifecycle"]


@dataclass(frozen=True)
class ExperimentPage:
    experiments: tuple[ExperimentView, ...]
    #: experiments that pass the filter in all pages
    total: int
    #: the cursor of the next page; None on the last
    next_cursor: int | None


@dataclass(frozen=True)
class Deletion:
    experiment_id: int
    #: rows removed per table
    removed: Mapping[str, int]
    #: the leases that were live when a forced delete removed them: agent → samples
    live_leases: Mapping[str, int]


class Lifecycle:
    """The labels, list, archive and delete of the experiments of ``learner``."""

    def __init__(self, learner: Learner) -> None:
        self.learner = learner

    def page(
        self, where: ExperimentFilter, cursor: int | None = None, limit: int | None = None
    ) -> ExperimentPage:
        """The experiments passing ``where`` after id ``cursor``, in id order, at most
        ``limit`` (None: all)."""
        now = self.learner.clock()
        with self.learner.store.read() as r:
            # one more than asked says whether there is a next page
            ask = -1 if limit is None else limit + 1
            rows, total = r.experiment_page(where, cursor or 0, ask)
            more = limit is not None and len(rows) > limit
            rows = rows[:limit] if limit is not None else rows
            views = tuple(experiment_view(r, row.id, now, row) for row in rows)
        return ExperimentPage(views, total, rows[-1].id if more else None)

    def label(self, experiment_id: int, labels: Mapping[str, Any]) -> ExperimentView:
        """Set some of name, tags and note (validated by the caller); the others are kept."""
        now = self.learner.clock()
        with self.learner.store.write() as tx:
            require_experiment(tx, experiment_id)
            tx.set_labels(experiment_id, labels, now)
            view = experiment_view(tx, experiment_id, now)
            self._publish(tx, experiment_id, "labels")
        return view

    def archive(self, experiment_id: int, archived: bool) -> ExperimentView:
        """Archive (or unarchive); archiving an archived experiment keeps its first time."""
        now = self.learner.clock()
        with self.learner.store.write() as tx:
            row = require_experiment(tx, experiment_id)
            if (row.archived_at is not None) == archived:
                return experiment_view(tx, experiment_id, now, row)
            tx.set_archived(experiment_id, now if archived else None, now)
            view = experiment_view(tx, experiment_id, now)
            self._publish(tx, experiment_id, "archived" if archived else "unarchived")
        return view

    def delete(self, experiment_id: int, *, force: bool = False) -> Deletion:
        now = self.learner.clock()
        with self.learner.store.write() as tx:
            require_experiment(tx, experiment_id)
            live = tx.live_leases(experiment_id, now)
            if live and not force:
                held = ", ".join(
                    f"{agent!r} holds {n} (until {until - now:.0f} s from now)"
                    for agent, n, until in live
                )
                raise Conflict(
                    f"experiment {experiment_id} has live leases: {held}; stop it and wait for "
                    "them to be answered or to expire, or delete with force=true (their results "
                    "are then refused)"
                )
            removed = tx.delete_experiment(experiment_id)
            self._publish(tx, experiment_id, "deleted")
        return Deletion(experiment_id, removed, {agent: n for agent, n, _ in live})

    def _publish(self, tx: Writer, experiment_id: int, change: str) -> None:
        publish = self.learner.publish
        data = {"experiment_id": experiment_id, "change": change}
        tx.on_commit(lambda: publish("experiment", data))
