"""Which experiments a list shows: the filters of ``GET /api/experiments`` as SQL.

The list is ordered by id and paged by keyset (``id > cursor``), so a page costs the same
wherever it is and an experiment created meanwhile never shifts the pages already read.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ephe.contract.labels import ArchivedFilter
from server.store.rows import Status, dumps


@dataclass(frozen=True)
class ExperimentFilter:
    """Every given condition must hold; None (or no tags) leaves it out."""

    status: Status | None = None
    task: str | None = None
    method: str | None = None
    #: the experiment carries every one of these tags
    tags: Sequence[str] = ()
    #: a case-insensitive part of the name or the note
    q: str | None = None
    archived: ArchivedFilter = "exclude"

    def where(self) -> tuple[str, list[Any]]:
        """The ``WHERE`` condition (never empty) and its parameters."""
        terms: list[str] = []
        params: list[Any] = []
        for name in ("status", "task", "method"):
            value = getattr(self, name)
            if value is not None:
                terms.append(f"{name} = ?")
                params.append(value)
        for tag in self.tags:
            # A tag has no quote or backslash (TAG_PATTERN), so its JSON text "tag" occurs in
            # the stored array exactly where the array holds that tag.
            terms.append("instr(tags, ?) > 0")
            params.append(dumps(tag))
        if self.q:
            terms.append("(instr(lower(name), ?) > 0 OR instr(lower(note), ?) > 0)")
            params += [self.q.lower()] * 2
        if self.archived == "exclude":
            terms.append("archived_at IS NULL")
        elif self.archived == "only":
            terms.append("archived_at IS NOT NULL")
        return (" AND ".join(terms) or "1 = 1"), params
