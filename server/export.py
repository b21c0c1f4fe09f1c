"""An experiment's export: every sample and every update as CSV or JSON Lines, a page at a time.

:func:`export_chunks` is a plain generator of encoded chunks; each step reads one page on its
own read transaction (keyset paging, so a page costs the same wherever it is) and encodes it,
so the HTTP layer can run each step off the event loop and memory stays one page whatever the
experiment's size. The formats, tables and columns are declared in :mod:`ephe.contract.export`.
Samples answered while an export runs appear answered or not depending on their page.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from ephe.contract.export import (
    ETA_PREFIX,
    SAMPLE_COLUMNS,
    SIGMA_PREFIX,
    THETA_PREFIX,
    UPDATE_COLUMNS,
    ExportFormat,
    ExportTable,
)
from server.reading import require_experiment
from server.records import sample_status
from server.store import ExperimentRow, SampleRow, Store, UpdateRow, dumps

#: values (θ, η, σ, returns) read per page: bounds the memory of one export
PAGE_VALUES = 200_000


def export_chunks(
    store: Store,
    row: ExperimentRow,
    fmt: ExportFormat,
    table: ExportTable | None,
    clock: Callable[[], float],
) -> Iterator[bytes]:
    """The encoded export of experiment ``row``: CSV of one ``table`` (default samples), or
    JSON Lines of the experiment, then its samples, then its updates (or one ``table``)."""
    names = row.param_names
    if fmt == "csv":
        if table == "updates":
            yield _csv_line(
                [*UPDATE_COLUMNS, *_prefixed(ETA_PREFIX, names), *_prefixed(SIGMA_PREFIX, names)]
            )
            for updates in _update_pages(store, row):
                yield _csv_lines([_update_csv(u) for u in updates])
        else:
            yield _csv_line([*SAMPLE_COLUMNS, *_prefixed(THETA_PREFIX, names)])
            for page in _sample_pages(store, row):
                now = clock()
                yield _csv_lines([_sample_csv(s, m, t, now) for s, m, t in page])
        return
    yield _json_line({"record": "experiment", **row.fields()})
    if table in (None, "samples"):
        for page in _sample_pages(store, row):
            now = clock()
            yield b"".join(_json_line(_sample_json(s, m, t, now, names)) for s, m, t in page)
    if table in (None, "updates"):
        for updates in _update_pages(store, row):
            yield b"".join(_json_line(_update_json(u, names)) for u in updates)


def require_exportable(store: Store, experiment_id: int) -> ExperimentRow:
    """The experiment's row (NotFound before any byte of the export is sent)."""
    with store.read() as r:
        return require_experiment(r, experiment_id)


def _sample_pages(
    store: Store, row: ExperimentRow
) -> Iterator[list[tuple[SampleRow, str | None, bool]]]:
    size = max(1, PAGE_VALUES // len(row.param_names))
    after = (-1, -1)
    while True:
        with store.read() as r:
            page = r.export_samples(row.id, after, size)
        if not page:
            return
        yield page
        last = page[-1][0]
        after = (last.iteration, last.idx)


def _update_pages(store: Store, row: ExperimentRow) -> Iterator[list[UpdateRow]]:
    size = max(1, PAGE_VALUES // (2 * len(row.param_names) + 2 * row.n_per_iteration))
    since = 0
    while True:
        with store.read() as r:
            page = r.updates(row.id, since, size)
        if not page:
            return
        yield page
        since = page[-1].iteration + 1


def _sample_fields(sample: SampleRow, has_trajectory: bool, now: float) -> list[Any]:
    """The values of :data:`SAMPLE_COLUMNS` but the last (metrics), in order."""
    return [
        sample.id,
        sample.iteration,
        sample.idx,
        sample_status(sample, now),
        sample.ret,
        sample.agent,
        sample.lease_agent,
        sample.lease_count,
        sample.leased_at,
        sample.answered_at,
        sample.completed_iteration,
        has_trajectory,
    ]


def _sample_csv(
    sample: SampleRow, metrics: str | None, has_trajectory: bool, now: float
) -> list[Any]:
    return [*_sample_fields(sample, has_trajectory, now), metrics, *sample.theta]


def _sample_json(
    sample: SampleRow, metrics: str | None, has_trajectory: bool, now: float, names: Sequence[str]
) -> dict[str, Any]:
    values = _sample_fields(sample, has_trajectory, now)
    record: dict[str, Any] = {"record": "sample", **dict(zip(SAMPLE_COLUMNS, values, strict=False))}
    record["metrics"] = None if metrics is None else json.loads(metrics)
    record["theta"] = dict(zip(names, sample.theta, strict=True))
    return record


def _update_fields(u: UpdateRow) -> list[Any]:
    """The values of :data:`UPDATE_COLUMNS`, in order."""
    return [
        u.iteration,
        u.mean,
        u.sd,
        u.se,
        len(u.returns),
        u.discarded,
        u.baseline,
        u.note,
        u.finished_at,
    ]


def _update_csv(u: UpdateRow) -> list[Any]:
    return [*_update_fields(u), *u.eta, *u.sigma]


def _update_json(u: UpdateRow, names: Sequence[str]) -> dict[str, Any]:
    record: dict[str, Any] = {
        "record": "update",
        **dict(zip(UPDATE_COLUMNS, _update_fields(u), strict=True)),
    }
    record["eta"] = dict(zip(names, u.eta, strict=True))
    record["sigma"] = dict(zip(names, u.sigma, strict=True))
    record["returns"] = list(u.returns)
    record["weights"] = list(u.weights)
    return record


def _prefixed(prefix: str, names: Sequence[str]) -> list[str]:
    return [prefix + n for n in names]


def _cell(value: Any) -> Any:
    # booleans as JSON writes them (pandas reads true/false as booleans); None as an empty cell
    if isinstance(value, bool):
        return "true" if value else "false"
    return value


def _csv_lines(rows: Sequence[Sequence[Any]]) -> bytes:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerows([_cell(v) for v in r] for r in rows)
    return out.getvalue().encode()


def _csv_line(row: Sequence[Any]) -> bytes:
    return _csv_lines([row])


def _json_line(record: dict[str, Any]) -> bytes:
    return (dumps(record) + "\n").encode()
