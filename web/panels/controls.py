"""Controls of one view: which experiment is in focus, pause / resume / stop it, create one.

A new experiment comes from a task's settings as the paper states them (``ephe.contract``'s
task defaults) with a method the server lists (``GET /api/methods``), or repeats the focused
one's settings with a new seed (for tasks without defaults).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import viser

from ephe.client import ServerError, ServerUnreachable
from ephe.contract import TASK_DEFAULTS, ExperimentBody, StatusAction
from ephe.contract import Experiment as ExperimentJSON
from web.access import OperatorLock
from web.records import Experiment
from web.view_state import ViewState
from web.widgets import set_value

Action = StatusAction
_NO_METHODS = ("(none listed)",)


class Steering(Protocol):
    """The server's routes the controls call (``ephe.client.LearnerClient``)."""

    def set_status(self, experiment_id: int, action: Action) -> object: ...

    def create_experiment(self, body: ExperimentBody) -> ExperimentJSON: ...


_NONE = "(none)"
_LOCKED = (
    '<div data-testid="operator" style="font-size:12px">Read-only: creating, pausing and '
    "stopping need the operator token.</div>"
)
_UNLOCKED = '<div data-testid="operator" style="font-size:12px">Controls unlocked.</div>'


class Controls:
    """``on_focus`` is told the experiment chosen, ``on_created`` the one just created."""

    def __init__(
        self,
        client: viser.ClientHandle,
        state: ViewState,
        api: Steering,
        operator: OperatorLock,
        *,
        on_focus: Callable[[int | None], None],
        on_created: Callable[[int], None],
        clock: Callable[[], float],
    ) -> None:
        self.client = client
        self.gui = gui = client.gui
        self.state = state
        self.api = api
        self.on_focus = on_focus
        self.on_created = on_created
        self.clock = clock
        self.presets = dict(TASK_DEFAULTS)
        self._focus_labels: dict[str, int] = {}
        self.lock = operator
        #: this browser may create, pause, resume and stop (checked in every action)
        self.operator = not operator.required
        if operator.required:
            self._build_operator()
        with gui.add_folder("Focus"):
            self.focus_input = gui.add_dropdown(
                "Experiment", (_NONE,), hint="its episode, parameters and controls"
            )
            self.status = gui.add_html("")
            self.pause_button = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
            self.resume_button = gui.add_button(
                "Resume", icon=viser.Icon.PLAYER_PLAY, visible=False
            )
            self.stop_button = gui.add_button(
                "Stop", icon=viser.Icon.PLAYER_STOP, color="red", visible=False
            )
        self.focus_input.on_update(self._on_focus)
        self.pause_button.on_click(lambda e: self._status("pause"))
        self.resume_button.on_click(lambda e: self._status("resume"))
        self.stop_button.on_click(self._on_stop)

    def _build_operator(self) -> None:
        gui = self.gui
        with gui.add_folder("Operator"):
            self.operator_status = gui.add_html(_LOCKED)
            self.token_input = gui.add_text(
                "Operator token", "", hint="the dashboard's --operator-token; viewing needs none"
            )
            self.unlock_button = gui.add_button("Unlock controls", icon=viser.Icon.LOCK_OPEN)
        self.unlock_button.on_click(self._on_unlock)

    def _on_unlock(self, event: Any) -> None:
        given = str(self.token_input.value)
        set_value(self.token_input, "")
        verdict = self.lock.try_token(given)
        if verdict == "operator":
            self.operator = True
            self.operator_status.content = _UNLOCKED
            self.unlock_button.visible = self.token_input.visible = False
        elif verdict == "wait":
            self._error("Not checked", f"Try again in {self.lock.wait_left():.0f} s.")
        else:
            self._error("Wrong operator token", "The controls stay read-only.")

    def allowed(self, what: str) -> bool:
        """Whether this browser may change things; if not, it is told why."""
        if not self.operator:
            self._error(
                f"Could not {what}",
                "This page is read-only: enter the operator token under Operator first.",
            )
        return self.operator

    def build_create(self) -> None:
        """The "New experiment" folder (placed by the view, after what it shows in between)."""
        gui = self.gui
        with gui.add_folder("New experiment", expand_by_default=False):
            tasks = tuple(self.presets)
            self.task_input = gui.add_dropdown("Task", tasks, initial_value="cartpole")
            methods = self.state.lab.methods() or _NO_METHODS
            self.method_input = gui.add_dropdown(
                "Method", methods, hint="the methods the server lists (GET /api/methods)"
            )
            first = self.presets["cartpole"]
            self.iterations_input = gui.add_number(
                "Iterations", first.max_iterations, min=1, max=1_000_000, step=1
            )
            self.n_input = gui.add_number("N per iteration", first.n_per_iteration, min=2, step=1)
            self.create_button = gui.add_button("Create", icon=viser.Icon.PLUS)
            self.again_button = gui.add_button(
                "New run like the focused one", icon=viser.Icon.COPY, disabled=True
            )
        self.task_input.on_update(self._on_task)
        self.create_button.on_click(self._on_create)
        self.again_button.on_click(self._on_again)

    # -- the focus -------------------------------------------------------------------------

    def set_focus_options(self, entries: Sequence[tuple[Experiment, bool]]) -> None:
        labels = {f"#{e.id} {e.task} · {e.method}": e.id for e, _ in entries}
        self._focus_labels = labels
        options = tuple(labels) or (_NONE,)
        chosen = next((f"#{e.id} {e.task} · {e.method}" for e, on in entries if on), options[0])
        if tuple(self.focus_input.options) != options:
            self.focus_input.options = options
        if self.focus_input.value != chosen:
            set_value(self.focus_input, chosen)

    def _on_focus(self, event: Any) -> None:
        if event.client is None:
            return
        self.on_focus(self._focus_labels.get(self.focus_input.value))

    def refresh(self) -> None:
        """Show the buttons that apply to the focused experiment's status."""
        focus = self.state.focus
        e = None if focus is None else self.state.lab.experiment(focus)
        status = None if e is None else e.status
        self.pause_button.visible = status == "running"
        self.resume_button.visible = status == "paused"
        self.stop_button.visible = status in ("running", "paused")
        self.again_button.disabled = e is None
        if e is None:
            text = "Choose an experiment to look at closely."
        else:
            agents = e.agents_at_work(self.clock())
            total = "∞" if e.max_iterations is None else e.max_iterations
            text = (
                f"<b>{e.status}</b>, iteration {e.iteration} of {total}, "
                f"{e.answered}/{e.n_per_iteration} answered, "
                f"{len(agents)} agent{'s' * (len(agents) != 1)} at work"
            )
        content = f'<div style="font-size:12px">{text}</div>'
        if self.status.content != content:
            self.status.content = content
        self._refresh_methods()

    def _refresh_methods(self) -> None:
        """The Method dropdown: the server's list (kept in its order), once it is read."""
        methods = self.state.lab.methods() or _NO_METHODS
        if tuple(self.method_input.options) != methods:
            self.method_input.options = methods
            if self.method_input.value not in methods:
                set_value(self.method_input, methods[0])

    def _status(self, action: Action) -> None:
        focus = self.state.focus
        if focus is None or not self.allowed(f"{action} #{focus}"):
            return
        try:
            self.api.set_status(focus, action)
        except (ServerError, ServerUnreachable) as e:
            self._error(f"Could not {action} #{focus}", str(e))

    def _on_stop(self, event: Any) -> None:
        focus = self.state.focus
        if focus is None:
            return
        client = self.client
        with client.gui.add_modal(f"Stop experiment #{focus}?") as modal:
            client.gui.add_markdown(
                "Stopping finishes it now: agents are told to stop, and results that come "
                "later are kept on record but not used. It cannot be resumed."
            )
            confirm = client.gui.add_button("Stop it", color="red")
            cancel = client.gui.add_button("Cancel")

        def on_confirm(_: Any) -> None:
            modal.close()
            self._status("stop")

        confirm.on_click(on_confirm)
        cancel.on_click(lambda _: modal.close())

    # -- creating --------------------------------------------------------------------------

    def _on_task(self, event: Any) -> None:
        preset = self.presets[self.task_input.value]
        set_value(self.iterations_input, preset.max_iterations)
        set_value(self.n_input, preset.n_per_iteration)

    def _on_create(self, event: Any) -> None:
        preset = self.presets[self.task_input.value]
        body = preset.experiment_body(
            self.method_input.value,
            max_iterations=int(self.iterations_input.value),
            n_per_iteration=int(self.n_input.value),
        )
        self._create(body)

    def _on_again(self, event: Any) -> None:
        focus = self.state.focus
        e = None if focus is None else self.state.lab.experiment(focus)
        if e is not None:
            self._create(e.same_settings_body())

    def _create(self, body: ExperimentBody) -> None:
        if not self.allowed("create the experiment"):
            return
        try:
            created = self.api.create_experiment(body)
        except (ServerError, ServerUnreachable) as e:
            self._error("Could not create the experiment", str(e))
            return
        experiment_id = int(created["id"])
        self.client.add_notification(
            f"Created experiment #{experiment_id}",
            f"{created['method']} on {created['task']}: start agents with "
            f"`ephe-agent sim --experiment {experiment_id}`.",
            auto_close_seconds=8.0,
            color="green",
        )
        self.on_created(experiment_id)

    def _error(self, title: str, detail: str) -> None:
        self.client.add_notification(title, detail, auto_close_seconds=8.0, color="red")
