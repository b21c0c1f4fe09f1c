"""The client's calls of an experiment's life beside its learning: list pages with filters,
labels, archive and unarchive, delete, and the export streamed into a file.

:class:`LifecycleCalls` is part of :class:`~ephe.client.learner.LearnerClient`, which
provides the request loop these calls go through.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any, BinaryIO, cast

import httpx

from ephe.client.errors import server_error, unreachable
from ephe.client.pages import ExperimentPage, read_page
from ephe.client.retry import Safety
from ephe.contract import Deletion, Experiment, ExperimentStatus
from ephe.contract.export import ExportFormat, ExportTable
from ephe.contract.labels import ArchivedFilter

REPEATABLE, ONCE = Safety.REPEATABLE, Safety.ONCE


class LifecycleCalls:
    """Mixed into :class:`~ephe.client.learner.LearnerClient`."""

    base_url: str
    _http: httpx.Client

    #: LearnerClient's request loop (its ``read`` hands back what a response is turned into)
    request: Callable[..., Any]

    def experiment_page(
        self,
        *,
        status: ExperimentStatus | None = None,
        task: str | None = None,
        method: str | None = None,
        tags: Sequence[str] = (),
        q: str | None = None,
        archived: ArchivedFilter = "exclude",
        limit: int | None = None,
        cursor: int | None = None,
    ) -> ExperimentPage:
        """One page of the experiments that pass every filter given (archived ones only when
        ``archived`` says), in id order; ``limit`` None: all in one page."""
        params = {
            "status": status,
            "task": task,
            "method": method,
            "tag": list(tags) or None,
            "q": q,
            "archived": archived,
            "limit": limit,
            "cursor": cursor,
        }
        return cast(
            ExperimentPage,
            self.request(
                "GET", "/api/experiments", safety=REPEATABLE, params=params, read=read_page
            ),
        )

    def iter_experiments(self, *, page_size: int = 200, **filters: Any) -> Iterator[Experiment]:
        """Every experiment that passes ``filters`` (as :meth:`experiment_page`), a page at
        a time."""
        cursor: int | None = None
        while True:
            page = self.experiment_page(limit=page_size, cursor=cursor, **filters)
            yield from page.experiments
            if page.next_cursor is None:
                return
            cursor = page.next_cursor

    def label(
        self,
        experiment_id: int,
        *,
        name: str | None = None,
        tags: Sequence[str] | None = None,
        note: str | None = None,
    ) -> Experiment:
        """Change the name, the tags (the whole list) or the note; None keeps it."""
        body: dict[str, Any] = {"name": name, "tags": None if tags is None else list(tags)}
        body["note"] = note
        body = {k: v for k, v in body.items() if v is not None}
        path = f"/api/experiments/{experiment_id}"
        # setting the same labels twice is setting them once: safe to repeat
        return cast(Experiment, self.request("PATCH", path, safety=REPEATABLE, json=body))

    def archive(self, experiment_id: int) -> Experiment:
        path = f"/api/experiments/{experiment_id}/archive"
        return cast(Experiment, self.request("POST", path, safety=REPEATABLE))

    def unarchive(self, experiment_id: int) -> Experiment:
        path = f"/api/experiments/{experiment_id}/unarchive"
        return cast(Experiment, self.request("POST", path, safety=REPEATABLE))

    def delete_experiment(self, experiment_id: int, *, force: bool = False) -> Deletion:
        """Remove the experiment and all its rows; refused (409) while agents hold live
        leases unless ``force``. Not repeated after it may have been done: a repeat would
        answer 404 for a delete that succeeded."""
        path = f"/api/experiments/{experiment_id}"
        params = {"force": "true" if force else None}
        return cast(Deletion, self.request("DELETE", path, safety=ONCE, params=params))

    def export(
        self,
        experiment_id: int,
        out: BinaryIO,
        *,
        format: ExportFormat = "csv",
        table: ExportTable | None = None,
    ) -> int:
        """Write the experiment's export to ``out`` as it streams in; the bytes written. Not
        repeated once bytes have arrived (``out`` would hold them twice)."""
        path = f"/api/experiments/{experiment_id}/export"
        params = {k: v for k, v in {"format": format, "table": table}.items() if v is not None}
        what = f"GET {path}"
        try:
            with self._http.stream("GET", path, params=params) as response:
                if response.status_code >= 400:
                    response.read()
                    raise server_error(response, what)
                written = 0
                for chunk in response.iter_bytes():
                    out.write(chunk)
                    written += len(chunk)
                return written
        except httpx.TransportError as e:
            raise unreachable(what, self.base_url, e) from e
