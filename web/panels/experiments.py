"""The left panel's top: which server (and the link), every experiment in a table, and the
Compare folder that ticks the experiments to plot and chooses how curves are grouped."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import viser

from web import html
from web.curves import Grouping
from web.model import Connection
from web.records import Experiment
from web.view_state import Axis, ViewState

GROUPINGS: dict[str, Grouping] = {
    "each run": "runs",
    "runs of a method pooled (mean ± SE over runs)": "methods",
}
AXES: dict[str, Axis] = {"iterations": "iterations", "episodes (as bench.compare)": "episodes"}
#: How often the table is redrawn without a change (the agents' ages), s.
TABLE_EVERY = 2.0


class ExperimentsPanel:
    """``on_select(experiment_id, on)`` is told a tick or untick by the person."""

    def __init__(
        self,
        gui: viser.GuiApi,
        state: ViewState,
        on_select: Callable[[int, bool], None],
    ) -> None:
        self.gui = gui
        self.state = state
        self.on_select = on_select
        self.header = gui.add_html("")
        with gui.add_folder("Experiments"):
            self.table = gui.add_html("")
            self.archived_input = gui.add_checkbox(
                "Show archived",
                False,
                hint="list archived experiments too (they hand out no leases)",
            )
        self.compare = gui.add_folder("Compare")
        with self.compare:
            self.grouping_input = gui.add_dropdown(
                "Curves", tuple(GROUPINGS), initial_value="each run"
            )
            self.axis_input = gui.add_dropdown(
                "x axis", tuple(AXES), hint="episodes: what each run has spent, a robot's cost"
            )
        self.grouping_input.on_update(self._on_grouping)
        self.axis_input.on_update(self._on_axis)
        self.archived_input.on_update(self._on_archived)
        self.checkboxes: dict[int, Any] = {}
        self._table_html = ""
        self._last_table = 0.0

    def _on_grouping(self, event: Any) -> None:
        if event.client is None:
            return
        with self.state.lock:
            self.state.grouping = GROUPINGS[self.grouping_input.value]
        self.state.mark(plots=True, experiments=True)

    def _on_axis(self, event: Any) -> None:
        if event.client is None:
            return
        with self.state.lock:
            self.state.axis = AXES[self.axis_input.value]
        self.state.mark(plots=True, params=True)

    def _on_archived(self, event: Any) -> None:
        if event.client is None:
            return
        with self.state.lock:
            self.state.show_archived = bool(self.archived_input.value)
        self.state.mark(experiments=True, plots=True)

    def render_header(self, server_url: str, token: bool, link: Connection, now: float) -> None:
        content = html.header(server_url, token, link, now)
        if self.header.content != content:
            self.header.content = content

    def render_table(self, now: float, force: bool = False) -> None:
        """The table, if it changed (or its ages are ``TABLE_EVERY`` old, or ``force``)."""
        if not force and self._table_html and now - self._last_table < TABLE_EVERY:
            return
        self._last_table = now
        state = self.state
        content = html.experiments_table(
            state.listed(), state.experiment_colors(), state.focus, now
        )
        if content != self._table_html:
            self._table_html = content
            self.table.content = content

    def sync(self, experiments: Mapping[int, Experiment]) -> list[int]:
        """One checkbox per experiment listed; returns the ids of those that went away."""
        gone = [k for k in self.checkboxes if k not in experiments]
        for experiment_id in gone:
            self.checkboxes.pop(experiment_id).remove()
        for e in experiments.values():
            if e.id in self.checkboxes:
                continue
            with self.compare:
                box = self.gui.add_checkbox(
                    # Non-breaking hyphens: a long label wraps at the space, not in the name.
                    f"#{e.id} {e.method.replace('-', chr(0x2011))}",
                    e.id in self.state.selected,
                    order=-float(e.id),
                    hint=f"{e.name} ({e.task})",
                )
            box.on_update(self._ticked(e.id))
            self.checkboxes[e.id] = box
        return gone

    def _ticked(self, experiment_id: int) -> Callable[[Any], None]:
        def changed(event: Any) -> None:
            if event.client is None:
                return
            self.on_select(experiment_id, bool(self.checkboxes[experiment_id].value))

        return changed

    def check(self, experiment_id: int, on: bool) -> None:
        box = self.checkboxes.get(experiment_id)
        if box is not None and box.value != on:
            box.value = on
