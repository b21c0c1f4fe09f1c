"""One browser's dashboard: its view state (:mod:`web.view_state`) and its panels
(:mod:`web.panels`: experiments, learning, episode, controls), and when they redraw.

Each browser has its own view (its own selection, plots and replay), built on viser's
per-client GUI and scene, so people watching the same lab do not change each other's page.
Changes in the lab state only mark what a view must redraw; the dashboard's ticker then calls
:meth:`ClientView.tick`, which redraws at most every ``PLOT_INTERVAL`` seconds (a burst of
finished iterations costs one redraw) and animates the replay. Panels talk back only through
the callbacks given to them (a focus chosen, a tick, an experiment created).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import Executor
from typing import Any, cast

import viser

from ephe.client import LearnerClient, ServerError, ServerUnreachable
from web.access import OperatorLock
from web.model import LabState
from web.palette import MAX_CURVES
from web.panels.controls import Controls
from web.panels.episode import EpisodePanel, Which
from web.panels.experiments import ExperimentsPanel
from web.panels.labels import LabelsPanel
from web.panels.learning import LearningPanel
from web.success import SuccessReader
from web.view_state import ViewState

#: told (client id, [(experiment, iteration)], time) when iterations are first plotted
OnPush = Callable[[int, list[tuple[int, int]], float], None]


class ClientView:
    def __init__(
        self,
        client: viser.ClientHandle,
        lab: LabState,
        api: LearnerClient,
        executor: Executor,
        wake: Callable[[], None],
        clock: Callable[[], float] = time.time,
        operator: OperatorLock | None = None,
        on_push: OnPush | None = None,
    ) -> None:
        self.client = client
        self.api = api
        self.clock = clock
        self.on_push = on_push
        self._plotted: dict[int, int] = {}
        self.state = ViewState(lab, wake)
        self.closed = False
        self._pending: set[int] = set()
        self._applied_focus: int | None = None
        self._build(executor, operator or OperatorLock(None, clock, open_without_token=True))
        self.state.default_selection()
        self._unsubscribe = lab.subscribe(self.state.on_change)

    def _build(self, executor: Executor, operator: OperatorLock) -> None:
        gui = self.client.gui
        gui.configure_theme(
            titlebar_content=None,
            control_width="large",
            show_logo=False,
            show_share_button=False,
            brand_color=(78, 121, 167),
        )
        gui.main_panel.dock_left()
        gui.main_panel.set_width(410)
        self.experiments = ExperimentsPanel(gui, self.state, self.set_selected)
        self.controls = Controls(
            self.client,
            self.state,
            self.api,
            operator,
            on_focus=self._chosen_focus,
            on_created=self.select_when_listed,
            clock=self.clock,
        )
        success = SuccessReader(self._samples, executor, lambda: self.state.mark(plots=True))
        self.learning = LearningPanel(
            gui, self.client.atomic, self.state, success, self._pushed if self.on_push else None
        )
        self.learning.build_distribution()
        self.controls.build_create()
        self.labels = LabelsPanel(
            self.client, self.state, self.api, executor, self.controls.allowed
        )
        right = gui.add_panel()
        with right.add_tab("Learning", viser.Icon.CHART_LINE):
            self.learning.build_plots()
        right.dock_right()
        right.set_width(500)
        self.episodes = EpisodePanel(
            self.client, self.state, self._trajectory, executor, self.clock
        )

    def close(self) -> None:
        self.closed = self.episodes.closed = True
        self._unsubscribe()

    # -- reading the server (for the panels, in the background) ----------------------------

    def _trajectory(
        self, experiment_id: int, iteration: int | None, which: Which
    ) -> Mapping[str, Any] | None:
        try:
            sample = self.api.trajectory(experiment_id, iteration, which)
        except (ServerError, ServerUnreachable):
            return None
        return cast(Mapping[str, Any] | None, sample)

    def _samples(self, experiment_id: int, iteration: int) -> Iterator[Mapping[str, Any]]:
        """An iteration's answered samples with their metrics, highest return first (the
        list omits metrics: each is read on its own, and only as far as it is wanted)."""
        listed = self.api.samples(experiment_id, iteration)["samples"]
        answered = [s for s in listed if s["return"] is not None]
        for s in sorted(answered, key=lambda s: -float(s["return"] or 0.0)):
            yield cast(Mapping[str, Any], self.api.sample(s["id"]))

    # -- what the tests and the ticker see -------------------------------------------------

    @property
    def selected(self) -> list[int]:
        return self.state.selected

    @property
    def focus(self) -> int | None:
        return self.state.focus

    @property
    def slots(self) -> dict[str, int]:
        return self.state.slots

    def next_due(self, now: float) -> float | None:
        """When this view next needs a tick (None: only when something changes)."""
        return self.state.next_due(now, self.episodes.next_frame(now))

    def tick(self, now: float) -> None:
        with self.state.lock:
            if self.closed:
                return
            due = self.state.take(now)
            if due.header:
                link = self.state.lab.connection
                self.experiments.render_header(self.api.base_url, bool(self.api.token), link, now)
            if due.listing:
                self._sync_experiments()
                self.controls.refresh()
                self.labels.refresh()
            self.experiments.render_table(now, force=due.listing)
            if due.plots and self.learning.render_plots():
                self.experiments.render_table(self.clock(), force=True)
            if due.params:
                self.learning.render_parameters()
            if self.state.focus in due.fresh:
                self.episodes.new_iteration()
            self.episodes.animate(now)

    def _pushed(self, experiment_ids: list[int]) -> None:
        assert self.on_push is not None
        new = []
        for experiment_id in experiment_ids:
            done = self._plotted.get(experiment_id, 0)
            n = self.state.lab.history_length(experiment_id)
            new += [(experiment_id, i) for i in range(done, n)]
            self._plotted[experiment_id] = n
        if new:
            self.on_push(self.client.client_id, new, self.clock())

    # -- experiments, selection and focus --------------------------------------------------

    def _sync_experiments(self) -> None:
        state = self.state
        experiments = {e.id: e for e in state.listed()}
        if not self.experiments.checkboxes and not state.selected and experiments:
            state.default_selection()
            state.mark(plots=True, params=True)
        for experiment_id in self.experiments.sync(experiments):
            if experiment_id in state.selected:
                state.selected.remove(experiment_id)
                state.mark(plots=True)
        if state.focus is not None and state.focus not in experiments:
            state.focus = None
        if state.focus is None and state.selected:
            state.focus = state.selected[0]
        for experiment_id in sorted(self._pending & set(experiments)):
            self._pending.discard(experiment_id)
            self.set_selected(experiment_id, True)
            self.set_focus(experiment_id)
        if state.focus != self._applied_focus:
            self.set_focus(state.focus)
        self._sync_focus_input()

    def select_when_listed(self, experiment_id: int) -> None:
        """Compare and focus an experiment as soon as the lab state has it (just created)."""
        with self.state.lock:
            self._pending.add(experiment_id)
        self.state.mark(experiments=True)

    def set_selected(self, experiment_id: int, on: bool) -> None:
        """Compare ``experiment_id`` or stop comparing it; the first one compared is focused."""
        state = self.state
        with state.lock:
            if on and experiment_id not in state.selected:
                if len(state.selected) >= MAX_CURVES:
                    self.client.add_notification(
                        "Too many curves",
                        f"At most {MAX_CURVES} experiments can be compared at once.",
                        auto_close_seconds=4.0,
                        color="orange",
                    )
                    self.experiments.check(experiment_id, False)
                    return
                state.selected.append(experiment_id)
            elif not on and experiment_id in state.selected:
                state.selected.remove(experiment_id)
            self.experiments.check(experiment_id, on)
            if state.focus is None and state.selected:
                self.set_focus(state.selected[0])
        state.mark(plots=True, params=True, experiments=True)

    def _chosen_focus(self, experiment_id: int | None) -> None:
        self.set_focus(experiment_id)
        self.state.wake()

    def set_focus(self, experiment_id: int | None) -> None:
        """The experiment whose episode, parameters and controls are shown."""
        state = self.state
        with state.lock:
            if experiment_id == state.focus == self._applied_focus:
                return
            state.focus = self._applied_focus = experiment_id
            e = None if experiment_id is None else state.lab.experiment(experiment_id)
            self.episodes.show_experiment(e)
            self._sync_focus_input()
            self.controls.refresh()
            self.labels.refresh()
        state.mark(params=True, experiments=True)

    def _sync_focus_input(self) -> None:
        # Any experiment can be in focus (its scene, parameters, controls), compared or not.
        self.controls.set_focus_options(
            [(e, e.id == self.state.focus) for e in reversed(self.state.listed())]
        )
