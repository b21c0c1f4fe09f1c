"""What the client makes of the answer of the experiment list: a page."""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import httpx

from ephe.contract import Experiment
from ephe.contract.labels import NEXT_CURSOR_HEADER, TOTAL_HEADER


@dataclass(frozen=True)
class ExperimentPage:
    """One page of ``GET /api/experiments``."""

    experiments: list[Experiment]
    #: the experiments that pass the filters, in all pages
    total: int
    #: pass as ``cursor`` for the next page; None on the last
    next_cursor: int | None


def read_page(response: httpx.Response) -> ExperimentPage:
    experiments = cast(list[Experiment], response.json())
    total = response.headers.get(TOTAL_HEADER)
    after = response.headers.get(NEXT_CURSOR_HEADER)
    return ExperimentPage(
        experiments,
        len(experiments) if total is None else int(total),
        None if after is None else int(after),
    )
