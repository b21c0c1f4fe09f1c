"""What the dashboard knows of the lab: experiments, their histories, live poses, and the
methods the server offers.

One :class:`LabState` is shared by the feed (which writes it from the server's REST routes and
event stream, on its own thread) and every open browser view (which read it). Writers hold a
lock for a few dictionary operations and then tell the listeners what changed; a listener only
marks what it must redraw, so a burst of events costs one redraw per view.

A history is kept in order with no holes: iteration k is at index k. An ``update`` event for an
iteration past the end (events were missed) is refused with the number of iterations held, and
the feed reads the rest from ``GET …/history?since=``.

An archived experiment's history is read only once some view asks to list archived experiments
(:meth:`LabState.want_archived`): a lab keeps many finished experiments, and a dashboard that
read each one's whole history at start-up would spend its first minutes on runs nobody looks at.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Literal

from web.records import Experiment, IterationRecord, Telemetry, with_agent

ChangeKind = Literal["experiments", "history", "telemetry", "connection"]


@dataclass(frozen=True)
class Change:
    kind: ChangeKind
    experiment_id: int | None = None


@dataclass(frozen=True)
class Connection:
    """How the feed's link to the server is."""

    state: Literal["connecting", "live", "reconnecting"] = "connecting"
    detail: str = ""
    since: float = 0.0  # dashboard clock
    retry_in: float | None = None


Listener = Callable[[Change], None]


class LabState:
    def __init__(self, clock: Callable[[], float] = time.time) -> None:
        self.clock = clock
        self._lock = threading.Lock()
        self._experiments: dict[int, Experiment] = {}
        self._updated: dict[int, tuple[int, float]] = {}  # (iteration, server updated_at)
        self._history: dict[int, list[IterationRecord]] = {}
        self._telemetry: dict[int, Telemetry] = {}
        self._received: dict[tuple[int, int], float] = {}  # (id, iteration) → dashboard clock
        self._connection = Connection(since=clock())
        #: the server's method names (``GET /api/methods``); None: it does not list them
        self._methods: tuple[str, ...] | None = None
        self._listeners: list[Listener] = []
        self._archived_wanted = False
        self._on_archived_wanted: list[Callable[[], None]] = []

    # -- listeners --------------------------------------------------------------------------

    def subscribe(self, listener: Listener) -> Callable[[], None]:
        with self._lock:
            self._listeners.append(listener)

        def unsubscribe() -> None:
            with self._lock:
                if listener in self._listeners:
                    self._listeners.remove(listener)

        return unsubscribe

    def _notify(self, change: Change) -> None:
        with self._lock:
            listeners = list(self._listeners)
        for listener in listeners:
            listener(change)

    def when_archived_wanted(self, callback: Callable[[], None]) -> None:
        """Call ``callback`` (once) when a view first asks for archived experiments."""
        with self._lock:
            wanted = self._archived_wanted
            if not wanted:
                self._on_archived_wanted.append(callback)
        if wanted:
            callback()

    def want_archived(self) -> None:
        """A view lists archived experiments: their histories are to be read from now on."""
        with self._lock:
            if self._archived_wanted:
                return
            self._archived_wanted = True
            callbacks, self._on_archived_wanted = self._on_archived_wanted, []
        for callback in callbacks:
            callback()

    def history_wanted(self, experiment: Experiment) -> bool:
        """Whether the feed reads ``experiment``'s history (see the module's docstring)."""
        with self._lock:
            return self._archived_wanted or not experiment.archived

    # -- reading ----------------------------------------------------------------------------

    def methods(self) -> tuple[str, ...]:
        """The methods a new experiment may use: the server's list, or, from a server that
        does not list them, those its experiments use (in order of first use)."""
        with self._lock:
            if self._methods is not None:
                return self._methods
            used = [self._experiments[k].method for k in sorted(self._experiments)]
        return tuple(dict.fromkeys(used))

    def methods_listed(self) -> bool:
        with self._lock:
            return self._methods is not None

    def set_methods(self, names: Sequence[str] | None) -> None:
        with self._lock:
            self._methods = None if names is None else tuple(names)
        self._notify(Change("experiments"))

    def experiments(self) -> list[Experiment]:
        with self._lock:
            return [self._experiments[k] for k in sorted(self._experiments)]

    def experiment(self, experiment_id: int) -> Experiment | None:
        with self._lock:
            return self._experiments.get(experiment_id)

    def history(self, experiment_id: int) -> tuple[IterationRecord, ...]:
        with self._lock:
            return tuple(self._history.get(experiment_id, ()))

    def history_length(self, experiment_id: int) -> int:
        with self._lock:
            return len(self._history.get(experiment_id, ()))

    def telemetry(self, experiment_id: int) -> Telemetry | None:
        with self._lock:
            return self._telemetry.get(experiment_id)

    def received_at(self, experiment_id: int, iteration: int) -> float | None:
        """When the dashboard learned of an iteration (for the lag benchmark)."""
        with self._lock:
            return self._received.get((experiment_id, iteration))

    @property
    def connection(self) -> Connection:
        with self._lock:
            return self._connection

    # -- writing ----------------------------------------------------------------------------

    def set_connection(self, connection: Connection) -> None:
        with self._lock:
            self._connection = connection
        self._notify(Change("connection"))

    def put_experiment(self, experiment: Experiment, updated_at: float) -> bool:
        """Take a REST snapshot of an experiment unless what is held is newer (an event may
        have moved it on while the snapshot was on its way)."""
        with self._lock:
            held = self._updated.get(experiment.id)
            if held is not None and (experiment.iteration, updated_at) < held:
                return False
            self._experiments[experiment.id] = experiment
            self._updated[experiment.id] = (experiment.iteration, updated_at)
            self._history.setdefault(experiment.id, [])
        self._notify(Change("experiments", experiment.id))
        return True

    def forget_missing(self, present: Sequence[int]) -> None:
        """Drop experiments the server no longer lists (another database behind the URL)."""
        keep = set(present)
        with self._lock:
            gone = [k for k in self._experiments if k not in keep]
            for k in gone:
                self._drop(k)
        for k in gone:
            self._notify(Change("experiments", k))

    def forget(self, experiment_id: int) -> None:
        """Drop an experiment deleted on the server."""
        with self._lock:
            held = experiment_id in self._experiments
            self._drop(experiment_id)
        if held:
            self._notify(Change("experiments", experiment_id))

    def _drop(self, experiment_id: int) -> None:
        self._experiments.pop(experiment_id, None)
        self._updated.pop(experiment_id, None)
        self._history.pop(experiment_id, None)
        self._telemetry.pop(experiment_id, None)

    def reset_history(self, experiment_id: int) -> None:
        """Forget a history that no longer matches the server's (another database behind the
        URL): it is read again, and the next snapshot of the experiment is taken whatever its
        time."""
        with self._lock:
            self._history[experiment_id] = []
            self._updated.pop(experiment_id, None)
        self._notify(Change("history", experiment_id))

    def extend_history(self, experiment_id: int, records: Sequence[IterationRecord]) -> int:
        """Append the records that continue the held history; returns how many were new.
        Records already held are skipped; a record past a hole stops the append."""
        now = self.clock()
        added = 0
        with self._lock:
            held = self._history.setdefault(experiment_id, [])
            for record in sorted(records, key=lambda r: r.iteration):
                if record.iteration < len(held):
                    continue
                if record.iteration > len(held):
                    break
                held.append(record)
                self._received.setdefault((experiment_id, record.iteration), now)
                added += 1
            if added:
                self._advance(experiment_id, held[-1], None)
        if added:
            self._notify(Change("history", experiment_id))
        return added

    def apply_update(self, experiment_id: int, record: IterationRecord, status: str | None) -> bool:
        """An ``update`` event. False if it does not continue the held history (a hole: read
        ``history?since=history_length``); a repeat of a held iteration is True and no change."""
        now = self.clock()
        with self._lock:
            held = self._history.setdefault(experiment_id, [])
            if record.iteration < len(held):
                return True
            if record.iteration > len(held):
                return False
            held.append(record)
            self._received.setdefault((experiment_id, record.iteration), now)
            self._advance(experiment_id, record, status)
        self._notify(Change("history", experiment_id))
        return True

    def _advance(self, experiment_id: int, record: IterationRecord, status: str | None) -> None:
        """The experiment after ``record``'s update: the next iteration, η and σ, no answers."""
        e = self._experiments.get(experiment_id)
        if e is None or e.iteration > record.iteration + 1:
            return
        self._experiments[experiment_id] = replace(
            e,
            iteration=record.iteration + 1,
            status=status or e.status,
            eta=record.eta,
            sigma=record.sigma,
            answered=0,
            leased=0,
        )
        self._updated[experiment_id] = (record.iteration + 1, record.finished_at)

    def apply_result(self, experiment_id: int, iteration: int, answered: int, agent: str) -> None:
        now = self.clock()
        with self._lock:
            e = self._experiments.get(experiment_id)
            if e is None:
                return
            e = with_agent(e, agent, now, answered=1) if agent else e
            if iteration == e.iteration:
                e = replace(e, answered=max(e.answered, answered))
            self._experiments[experiment_id] = e
        self._notify(Change("experiments", experiment_id))

    def apply_lease(self, experiment_id: int, agent: str, count: int) -> None:
        now = self.clock()
        with self._lock:
            e = self._experiments.get(experiment_id)
            if e is None:
                return
            self._experiments[experiment_id] = replace(
                with_agent(e, agent, now), leased=e.leased + count
            )
        self._notify(Change("experiments", experiment_id))

    def put_telemetry(self, telemetry: Telemetry) -> None:
        with self._lock:
            if telemetry.experiment_id not in self._experiments:
                return
            self._telemetry[telemetry.experiment_id] = telemetry
        self._notify(Change("telemetry", telemetry.experiment_id))
