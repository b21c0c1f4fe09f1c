"""The export of an experiment (``GET /api/experiments/{id}/export``): its formats, tables and
columns, declared once for the server that writes it and the clients that read it.

CSV carries one table per request (``table=samples`` or ``table=updates``); JSON Lines carries
both in one stream, each line an object whose ``"record"`` is ``"sample"`` or ``"update"``
(every sample first, in iteration and index order, then every update in iteration order).
"""

from __future__ import annotations

from typing import Final, Literal

ExportFormat = Literal["csv", "jsonl"]
ExportTable = Literal["samples", "updates"]
EXPORT_FORMATS: Final[tuple[ExportFormat, ...]] = ("csv", "jsonl")
EXPORT_TABLES: Final[tuple[ExportTable, ...]] = ("samples", "updates")

#: a sample's θ value of parameter ``name`` is the column ``THETA_PREFIX + name``
THETA_PREFIX: Final = "theta."
#: an update's η and σ of parameter ``name`` are ``ETA_PREFIX + name`` and ``SIGMA_PREFIX + name``
ETA_PREFIX: Final = "eta."
SIGMA_PREFIX: Final = "sigma."

#: a sample's columns before its θ values (CSV); in JSON Lines ``theta`` and ``metrics`` are
#: objects. status: answered, leased or free at the time of the export; lease_count: times
#: handed out; metrics: the agent's (in CSV as JSON text)
SAMPLE_COLUMNS: Final = (
    "sample_id",
    "iteration",
    "index",
    "status",
    "return",
    "agent",
    "lease_agent",
    "lease_count",
    "leased_at",
    "answered_at",
    "completed_iteration",
    "has_trajectory",
    "metrics",
)
#: an update's columns before its η and σ values (CSV)
UPDATE_COLUMNS: Final = (
    "iteration",
    "mean",
    "sd",
    "se",
    "n",
    "discarded",
    "baseline",
    "note",
    "finished_at",
)


def export_filename(experiment_id: int, table: ExportTable | None, fmt: ExportFormat) -> str:
    """The file name the server's ``Content-Disposition`` proposes."""
    part = "" if table is None else f"-{table}"
    return f"experiment-{experiment_id}{part}.{fmt}"
