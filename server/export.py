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

#: values (θ, η, σ, returns) read per page: bounds the memory of one export and how long one
#: page's encoding (C code that holds the interpreter lock) keeps the event loop waiting
PAGE_VALUES = 10_000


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
    keys = [dumps(n) for n in names]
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
            yield b"".join(_sample_json(s, m, t, now, keys) for s, m, t in page)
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


def _sample_fields(
    sample: SampleRow, has_trajectory: bool, now: float, flag: Callable[[bool], Any] = bool
) -> list[Any]:
    """The values of :data:`SAMPLE_COLUMNS` but the last (metrics), in order; ``flag``
    writes the booleans."""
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
        flag(sample.completed_iteration),
        flag(has_trajectory),
    ]


def _sample_csv(
    sample: SampleRow, metrics: str | None, has_trajectory: bool, now: float
) -> list[Any]:
    # θ as stored: a JSON array of numbers without spaces, whose items are CSV cells as they
    # are (decoding and encoding them again is most of what a row would cost)
    theta = sample.theta_json[1:-1].split(",")
    return [*_sample_fields(sample, has_trajectory, now, _text_flag), metrics, *theta]


def _sample_json(
    sample: SampleRow, metrics: str | None, has_trajectory: bool, now: float, keys: Sequence[str]
) -> bytes:
    """One JSON line; ``keys``: the parameter names as JSON strings. θ and the metrics are
    spliced in as stored (JSON text), not decoded and encoded again."""
    values = _sample_fields(sample, has_trajectory, now)
    head = dumps({"record": "sample", **dict(zip(SAMPLE_COLUMNS, values, strict=False))})
    theta = ",".join(
        f"{k}:{v}" for k, v in zip(keys, sample.theta_json[1:-1].split(","), strict=True)
    )
    return f'{head[:-1]},"metrics":{metrics or "null"},"theta":{{{theta}}}}}\n'.encode()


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


def _text_flag(value: bool) -> str:
    # booleans as JSON writes them (pandas reads true/false as booleans)
    return "true" if value else "false"


def _csv_lines(rows: Sequence[Sequence[Any]]) -> bytes:
    """CSV rows; None is an empty cell."""
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerows(rows)
    return out.getvalue().encode()


def _csv_line(row: Sequence[Any]) -> bytes:
    return _csv_lines([row])


def _json_line(record: dict[str, Any]) -> bytes:
    return (dumps(record) + "\n").encode()
