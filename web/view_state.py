"""What one browser looks at, apart from its widgets: the experiments it compares, the one in
focus, how curves are grouped and coloured, the parameter plotted, and what must be redrawn.

The panels read it and change it through :class:`ViewState`'s methods; nothing here touches
the GUI. Two locks: ``lock`` (re-entrant) guards the state and the widgets while a panel draws
or a callback runs; ``flags`` guards only the dirty flags, so that the stream thread marking
them never waits for a drawing.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

from web.curves import Grouping, Run, x_extent
from web.model import Change, LabState
from web.palette import COLORS
from web.records import Experiment

#: Shortest time between two redraws of a view's plots, s: a burst of finished iterations costs
#: one redraw. At 0.1 s four browsers drawing in software fell behind on two busy cores
#: (bench.dashboard_lag, docs/dashboard.md).
PLOT_INTERVAL = 0.25
#: ... and of its list of experiments (statuses, answers, agents), s.
LIST_INTERVAL = 0.5


@dataclass
class Dirty:
    experiments: bool = True
    plots: bool = True
    params: bool = True
    header: bool = True
    live: bool = False
    newest: set[int] = field(default_factory=set)  # experiments with a new iteration


@dataclass(frozen=True)
class Due:
    """What one tick draws (taken from the dirty flags, which it clears)."""

    header: bool
    listing: bool
    plots: bool
    params: bool
    fresh: frozenset[int]

    @property
    def drawing(self) -> bool:
        return self.plots or self.params


Axis = Literal["iterations", "episodes"]


class ViewState:
    def __init__(self, lab: LabState, wake: Callable[[], None]) -> None:
        self.lab = lab
        self.wake = wake
        self.lock = threading.RLock()
        self.flags = threading.Lock()
        self.dirty = Dirty()
        self.selected: list[int] = []
        self.focus: int | None = None
        self._show_archived = False
        self.grouping: Grouping = "runs"
        self.axis: Axis = "iterations"  # the plots' x
        self.slots: dict[str, int] = {}  # curve key → colour slot
        self.parameter: str | None = None
        self.last_plot = 0.0
        self.last_experiments = 0.0

    @property
    def show_archived(self) -> bool:
        """Whether this view lists archived experiments too (the Experiments panel's toggle)."""
        return self._show_archived

    @show_archived.setter
    def show_archived(self, shown: bool) -> None:
        self._show_archived = shown
        if shown:
            self.lab.want_archived()

    # -- dirty flags -----------------------------------------------------------------------

    def mark(self, **flags: bool) -> None:
        """Set dirty flags (``plots``, ``params``, ``experiments``, ``header``, ``live``)."""
        with self.flags:
            for name, value in flags.items():
                setattr(self.dirty, name, value)
        self.wake()

    def on_change(self, change: Change) -> None:
        """A listener of the lab state (feed thread): mark what to redraw; wake the ticker
        only when this view goes from nothing to do to something (a burst of results then
        costs one wake-up, and the ticker's schedule does the rest)."""
        with self.flags:
            d = self.dirty
            if change.kind == "connection":
                wake, d.header = not d.header, True
            elif change.kind == "experiments":
                wake, d.experiments = not d.experiments, True
            elif change.kind == "history" and change.experiment_id in self.selected:
                wake = not d.plots
                d.plots = d.params = True
                if change.experiment_id is not None:
                    d.newest.add(change.experiment_id)
            elif (
                change.kind == "history"
                and self.focus is not None
                and change.experiment_id == self.focus
            ):
                wake, d.params = not d.params, True
                d.newest.add(self.focus)
            elif change.kind == "telemetry" and change.experiment_id == self.focus:
                wake, d.live = not d.live, True
            else:
                return
        if wake:
            self.wake()

    def next_due(self, now: float, animating: float | None) -> float | None:
        """When the view next needs a tick (None: only when something changes);
        ``animating`` is the animation's next frame, if one runs."""
        with self.flags:
            d = self.dirty
            due: list[float] = [] if animating is None else [animating]
            if d.header or d.newest or d.live:
                due.append(now)
            if d.plots or d.params:
                due.append(self.last_plot + PLOT_INTERVAL)
            if d.experiments:
                due.append(self.last_experiments + LIST_INTERVAL)
            return min(due) if due else None

    def take(self, now: float) -> Due:
        """What is due at ``now``; clears those flags and moves the redraw times on."""
        with self.flags:
            d = self.dirty
            header = d.header or self.lab.connection.state == "reconnecting"
            d.header = False
            listing = d.experiments and now - self.last_experiments >= LIST_INTERVAL
            if listing:
                d.experiments = False
                self.last_experiments = now
            drawing = (d.plots or d.params) and now - self.last_plot >= PLOT_INTERVAL
            plots, params = drawing and d.plots, drawing and d.params
            if drawing:
                d.plots = d.params = False
                self.last_plot = now
            fresh, d.newest = frozenset(d.newest), set()
        return Due(header, listing, plots, params, fresh)

    def take_live(self) -> bool:
        """Whether a new live pose came since the last call."""
        with self.flags:
            moved, self.dirty.live = self.dirty.live, False
        return moved

    # -- what is compared ------------------------------------------------------------------

    def listed(self) -> list[Experiment]:
        """The experiments this view shows: archived ones only when asked."""
        return [e for e in self.lab.experiments() if self.show_archived or not e.archived]

    def default_selection(self) -> None:
        """The newest experiment and up to three more of its task, newest first."""
        experiments = self.listed()
        if not experiments:
            return
        newest = experiments[-1]
        self.selected = [e.id for e in reversed(experiments) if e.task == newest.task][:4]
        self.focus = newest.id

    def curve_key(self, experiment_id: int, task: str, method: str) -> str:
        return f"e{experiment_id}" if self.grouping == "runs" else f"m{task}/{method}"

    def runs(self) -> list[Run]:
        runs = []
        for experiment_id in self.selected:
            e = self.lab.experiment(experiment_id)
            if e is not None:
                runs.append(Run(e, self.lab.history(experiment_id)))
        return runs

    def experiment_colors(self) -> dict[int, str]:
        colors = {}
        for e in self.listed():
            key = self.curve_key(e.id, e.task, e.method)
            if e.id in self.selected and key in self.slots:
                colors[e.id] = COLORS[self.slots[key]]
        return colors

    def experiment_slots(self, runs: list[Run]) -> dict[int, int]:
        """Experiment id → the colour slot of its curve (for plots drawn per experiment)."""
        slots = {}
        for run in runs:
            e = run.experiment
            key = self.curve_key(e.id, e.task, e.method)
            if key in self.slots:
                slots[e.id] = self.slots[key]
        return slots


def common_episodes(runs: list[Run]) -> int | None:
    """The episodes an iteration spends, if every run spends the same (else None)."""
    per = {r.experiment.episodes_per_iteration for r in runs}
    return per.pop() if len(per) == 1 else None


def runs_extent(runs: list[Run]) -> int:
    """The x axis's length for ``runs``: their planned length or room to grow."""
    done = max((len(r.history) for r in runs), default=0)
    plans = [r.experiment.max_iterations for r in runs]
    planned = None if not plans or None in plans else max(p for p in plans if p is not None)
    return x_extent(done, planned)
