"""The embedded store: one SQLite file, every SQL statement of the service, explicit transactions.

- :mod:`server.store.schema`: the migrations, each applied with its own record;
- :mod:`server.store.rows`: the records (frozen dataclasses) and the tables' columns derived
  from them;
- :mod:`server.store.reads` and :mod:`server.store.writes`: the queries and the statements;
- :mod:`server.store.connection`: :class:`Store`, its connections, transactions and group
  commits (savepoints);
- :mod:`server.store.integrity` and :mod:`server.store.backup`: the check that refuses a
  damaged file, and the online backup.
"""

from server.store.connection import Store
from server.store.integrity import StoreDamaged
from server.store.reads import Reader
from server.store.rows import (
    EXPERIMENT_SPEC_COLUMNS,
    ExperimentRow,
    IdempotencyRow,
    RejectedRow,
    SampleRow,
    Status,
    UpdateRow,
    dumps,
    loads_opt,
)
from server.store.schema import MIGRATIONS
from server.store.writes import Writer

__all__ = [
    "EXPERIMENT_SPEC_COLUMNS",
    "MIGRATIONS",
    "ExperimentRow",
    "IdempotencyRow",
    "Reader",
    "RejectedRow",
    "SampleRow",
    "Status",
    "Store",
    "StoreDamaged",
    "UpdateRow",
    "Writer",
    "dumps",
    "loads_opt",
]
