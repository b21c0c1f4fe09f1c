"""An experiment's samples and updates as pandas DataFrames, for a notebook.

pandas is optional (``pip install 'ephe-lab[frames]'``); without it these functions raise an
ImportError that names the extra. The frames are read from the CSV export
(``GET /api/experiments/{id}/export``), whose columns :mod:`ephe.contract.export`
declares: a sample's θ value of parameter ``k`` is the column ``theta.k``; an update's η and σ
are ``eta.k`` and ``sigma.k``; a sample's ``metrics`` is a dict (None before its answer). Times
are Unix seconds; an empty cell (a sample not answered yet, an update without a baseline) is
NaN.
"""

from __future__ import annotations

import io
import json
from typing import TYPE_CHECKING, Any

from ephe.contract.export import ExportTable

if TYPE_CHECKING:
    from ephe.client.learner import LearnerClient

__all__ = ["samples_frame", "updates_frame"]


def _pandas() -> Any:
    try:
        import pandas as pd
    except ImportError as e:
        raise ImportError(
            "ephe.client.frame needs pandas: pip install 'ephe-lab[frames]' (or pip install pandas)"
        ) from e
    return pd


def samples_frame(client: LearnerClient, experiment_id: int) -> Any:
    """Every sample of the experiment, one row each, in iteration and index order."""
    return _frame(client, experiment_id, "samples")


def updates_frame(client: LearnerClient, experiment_id: int) -> Any:
    """Every update of the experiment, one row per finished iteration."""
    return _frame(client, experiment_id, "updates")


def _frame(client: LearnerClient, experiment_id: int, table: ExportTable) -> Any:
    pd = _pandas()  # before the download: a missing pandas costs no request
    buffer = io.BytesIO()
    client.export(experiment_id, buffer, format="csv", table=table)
    buffer.seek(0)
    # the notes and agent names stay text even when they look like numbers
    text_columns = {"agent": "string", "lease_agent": "string", "status": "string"}
    text_columns = text_columns if table == "samples" else {"note": "string"}
    frame = pd.read_csv(buffer, dtype=text_columns, keep_default_na=False, na_values=[""])
    if "metrics" in frame:
        # the column holds each sample's metrics as JSON text: give them as dicts (or None)
        frame["metrics"] = [None if pd.isna(m) else json.loads(m) for m in frame["metrics"]]
    return frame
