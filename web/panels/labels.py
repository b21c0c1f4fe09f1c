"""The focused experiment's labels (name, tags, note) and the download of its export.

Anyone looking sees the labels and may download the export (reading needs no operator); saving
labels is a change and needs the operator token, as pausing does. The export is read from the
server in the background and handed to the browser as a file (viser's file download), so the
page never waits on it.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from concurrent.futures import Executor
from html import escape
from typing import Any

import viser

from ephe.client import ServerError, ServerUnreachable
from ephe.client.lifecycle import LifecycleCalls
from ephe.contract.export import ExportFormat, ExportTable, export_filename
from web.records import Experiment
from web.view_state import ViewState
from web.widgets import set_value

#: what the Export dropdown offers: (format, table)
EXPORTS: dict[str, tuple[ExportFormat, ExportTable | None]] = {
    "samples (CSV)": ("csv", "samples"),
    "updates (CSV)": ("csv", "updates"),
    "everything (JSON Lines)": ("jsonl", None),
}


#: the server's routes the panel calls (part of ``ephe.client.LearnerClient``)
Labelling = LifecycleCalls


def parse_tags(text: str) -> list[str]:
    """Tags as typed: separated by commas or spaces, empty ones dropped, order kept."""
    seen: dict[str, None] = {}
    for part in text.replace(",", " ").split():
        seen.setdefault(part, None)
    return list(seen)


def labels_html(e: Experiment | None) -> str:
    if e is None:
        return '<div data-testid="labels" style="font-size:12px">No experiment in focus.</div>'
    tags = (
        " ".join(f'<code style="margin-right:4px">{escape(t)}</code>' for t in e.tags)
        or "<i>no tags</i>"
    )
    note = escape(e.note).replace("\n", "<br>") if e.note else "<i>no note</i>"
    return (
        f'<div data-testid="labels" style="font-size:12px"><b>#{e.id} {escape(e.name)}</b>'
        f"<div>{tags}</div><div>{note}</div></div>"
    )


class LabelsPanel:
    """``allowed(what)`` says whether this browser may change things (and tells it if not)."""

    def __init__(
        self,
        client: viser.ClientHandle,
        state: ViewState,
        api: Labelling,
        executor: Executor,
        allowed: Callable[[str], bool],
    ) -> None:
        self.client = client
        self.state = state
        self.api = api
        self.executor = executor
        self.allowed = allowed
        gui = client.gui
        self._shown: tuple[int, str, tuple[str, ...], str] | None = None
        with gui.add_folder("Labels and export", expand_by_default=False):
            self.view = gui.add_html(labels_html(None))
            self.name_input = gui.add_text("Name", "")
            self.tags_input = gui.add_text("Tags", "", hint="separated by commas or spaces")
            self.note_input = gui.add_text("Note", "", multiline=True)
            self.save_button = gui.add_button("Save labels", icon=viser.Icon.TAG)
            self.export_input = gui.add_dropdown("Export", tuple(EXPORTS))
            self.download_button = gui.add_button("Download", icon=viser.Icon.DOWNLOAD)
        self.save_button.on_click(self._on_save)
        self.download_button.on_click(self._on_download)

    def refresh(self) -> None:
        """Show the focused experiment's labels; the inputs follow when they change."""
        focus = self.state.focus
        e = None if focus is None else self.state.lab.experiment(focus)
        content = labels_html(e)
        if self.view.content != content:
            self.view.content = content
        shown = None if e is None else (e.id, e.name, e.tags, e.note)
        if shown != self._shown:
            self._shown = shown
            set_value(self.name_input, "" if e is None else e.name)
            set_value(self.tags_input, "" if e is None else ", ".join(e.tags))
            set_value(self.note_input, "" if e is None else e.note)
        self.save_button.disabled = self.download_button.disabled = e is None

    def _on_save(self, event: Any) -> None:
        focus = self.state.focus
        if focus is None or not self.allowed(f"label #{focus}"):
            return
        name = str(self.name_input.value).strip()
        try:
            self.api.label(
                focus,
                name=name or None,
                tags=parse_tags(str(self.tags_input.value)),
                note=str(self.note_input.value),
            )
        except (ServerError, ServerUnreachable) as e:
            self._error(f"Could not label #{focus}", str(e))

    def _on_download(self, event: Any) -> None:
        focus = self.state.focus
        if focus is None:
            return
        fmt, table = EXPORTS[self.export_input.value]
        self.executor.submit(self._download, focus, fmt, table)

    def _download(self, experiment_id: int, fmt: ExportFormat, table: ExportTable | None) -> None:
        buffer = io.BytesIO()
        try:
            self.api.export(experiment_id, buffer, format=fmt, table=table)
        except (ServerError, ServerUnreachable) as e:
            self._error(f"Could not export #{experiment_id}", str(e))
            return
        name = export_filename(experiment_id, table, fmt)
        self.client.send_file_download(name, buffer.getvalue(), save_immediately=True)

    def _error(self, title: str, detail: str) -> None:
        self.client.add_notification(title, detail, auto_close_seconds=8.0, color="red")
