"""Keeps a :class:`~web.model.LabState` in step with the server: the live events, and catching
up from the REST routes whenever the stream (re)opens or the server says ``reset``.

Catching up is idempotent: for each experiment it reads ``history?since=`` the iterations held,
so after a server restart (same database) the dashboard reads only what it missed, and after a
different database appears behind the same URL (an experiment of the same id created at
another time) it reads that experiment afresh. A snapshot that is merely older than the live
events (taken before an update the stream has already delivered) changes nothing.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from ephe.client import Backoff, EventStream, LearnerClient, ServerError, ServerUnreachable
from ephe.contract import Experiment as ExperimentJSON
from ephe.contract import ServerEvent
from web.model import Connection, LabState
from web.records import parse_experiment, parse_iteration, parse_telemetry


class Feed:
    def __init__(
        self,
        api: LearnerClient,
        state: LabState,
        *,
        backoff: Backoff | None = None,
        refresh_every: float = 15.0,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.api = api
        self.state = state
        self.clock = clock
        self.refresh_every = refresh_every
        self.stream = EventStream(
            api.base_url,
            token=api.token,
            on_open=self._on_open,
            on_event=self._on_event,
            on_down=self._on_down,
            backoff=backoff,
        )
        self._created: dict[int, float] = {}
        self._threads: list[threading.Thread] = []
        self._stop = threading.Event()
        self._wake = threading.Event()  # the list is to be read again now
        state.when_archived_wanted(self._wake.set)
        self._sync_lock = threading.Lock()
        self.catch_ups = 0

    def start(self) -> Feed:
        for target, name in ((self.stream.run, "ephe-feed-stream"), (self._refresh, "ephe-feed")):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)
        return self

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        self.stream.stop()
        for thread in self._threads:
            thread.join(5)

    # -- the stream's callbacks (its thread) -------------------------------------------------

    def _on_open(self) -> None:
        self.catch_up()
        self.state.set_connection(Connection("live", "", self.clock()))

    def _on_down(self, reason: str, retry_in: float) -> None:
        self.state.set_connection(Connection("reconnecting", reason, self.clock(), retry_in))

    def _on_event(self, event: ServerEvent) -> None:
        data = event.data
        if event.kind == "reset":
            self.catch_up()
            return
        experiment_id = data.get("experiment_id")
        if not isinstance(experiment_id, int):
            return
        if event.kind == "update":
            self._update(experiment_id, data.get("update") or {})
        elif event.kind == "result":
            self.state.apply_result(
                experiment_id,
                int(data.get("iteration", -1)),
                int(data.get("answered", 0)),
                str(data.get("agent") or ""),
            )
        elif event.kind == "lease":
            self.state.apply_lease(
                experiment_id, str(data.get("agent") or ""), len(data.get("sample_ids") or ())
            )
        elif event.kind == "telemetry":
            self.state.put_telemetry(parse_telemetry(data, self.clock()))
        elif event.kind == "experiment" and data.get("change") == "deleted":
            self.state.forget(experiment_id)
        elif event.kind == "experiment":
            self._read_experiment(experiment_id)

    def _update(self, experiment_id: int, update: dict[str, Any]) -> None:
        if self.state.experiment(experiment_id) is None:
            self._read_experiment(experiment_id)
            return
        record = parse_iteration(update)
        status = update.get("status")
        if not self.state.apply_update(experiment_id, record, status):
            # A hole: events were missed; read the iterations after those held (an archived
            # experiment's, once a view wants them: the catch-up after that reads them).
            held = self.state.experiment(experiment_id)
            if held is not None and self.state.history_wanted(held):
                self._read_history(experiment_id)

    # -- catching up from the REST routes ----------------------------------------------------

    def catch_up(self) -> None:
        """Read every experiment and the iterations of each not held yet."""
        with self._sync_lock:
            self._read_methods()
            listed = self._listed()
            self.state.forget_missing([int(e["id"]) for e in listed])
            for data in listed:
                self._take(data)
            self.catch_ups += 1

    def _listed(self) -> list[ExperimentJSON]:
        """Every experiment, archived ones too: each view shows those only when asked."""
        return self.api.experiment_page(archived="include").experiments

    def _take(self, data: ExperimentJSON) -> None:
        experiment = parse_experiment(data, self.api.clock_offset)
        held = self.state.experiment(experiment.id)
        known = self.state.history_length(experiment.id)
        created = float(data.get("created_at", 0.0))
        if held is not None and known and self._created.get(experiment.id) != created:
            # Not the experiment held: another database behind the URL. (A snapshot behind
            # the held history is only older than the stream, and says nothing of identity.)
            self.state.reset_history(experiment.id)
        self._created[experiment.id] = created
        self.state.put_experiment(experiment, float(data.get("updated_at", 0.0)))
        if experiment.iteration > self.state.history_length(
            experiment.id
        ) and self.state.history_wanted(experiment):
            self._read_history(experiment.id)

    def _read_methods(self) -> None:
        """The server's methods (read at each catch-up: a restarted server may offer others)."""
        try:
            methods = self.api.methods()
        except ServerError as e:
            if e.status != 404:
                raise
            self.state.set_methods(None)  # a server from before GET /api/methods
            return
        self.state.set_methods([m["name"] for m in methods])

    def _read_experiment(self, experiment_id: int) -> None:
        try:
            data = self.api.experiment(experiment_id)
        except ServerError:
            return
        with self._sync_lock:
            self._take(data)

    def _read_history(self, experiment_id: int) -> None:
        since = self.state.history_length(experiment_id)
        records = [parse_iteration(h) for h in self.api.history(experiment_id, since)]
        self.state.extend_history(experiment_id, records)

    def _refresh(self) -> None:
        """Every ``refresh_every`` s while live, re-read the list: agents age out of it and
        lease expiries change the progress without an event; and at once when a view first
        asks for archived experiments, whose histories are then read."""
        while True:
            self._wake.wait(self.refresh_every)
            self._wake.clear()
            if self._stop.is_set():
                return
            if self.state.connection.state != "live":
                continue
            try:
                with self._sync_lock:
                    for data in self._listed():
                        self._take(data)
            except (ServerError, ServerUnreachable):
                continue
