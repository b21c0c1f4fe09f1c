"""The records the store hands out, and the one declaration of each table's columns.

Each row is a frozen dataclass whose fields are the table's columns, in order; a field's
metadata names its column when the two differ (``ret`` is the column ``return``) and says how
the stored value is decoded and encoded. :class:`Table` derives the column list, the ``SELECT``
and ``INSERT`` statements and the mapping between rows and records from those fields, so a
column is written out once here (and once in its migration, which is history and never changes).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from functools import cached_property
from typing import TYPE_CHECKING, Any, Generic, Literal, TypeVar

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

Status = Literal["running", "paused", "finished"]

R = TypeVar("R", bound="DataclassInstance")


def dumps(value: Any) -> str:
    # allow_nan=False: a NaN that slipped past validation must fail loudly, not be stored.
    return json.dumps(value, allow_nan=False, separators=(",", ":"))


def loads_opt(text: str | None) -> Any:
    return None if text is None else json.loads(text)


def _json_tuple(text: str) -> tuple[float, ...]:
    return tuple(json.loads(text))


def _dumps_list(values: Sequence[Any]) -> str:
    return dumps(list(values))


def column(
    name: str | None = None,
    *,
    decode: Callable[[Any], Any] | None = None,
    encode: Callable[[Any], Any] | None = None,
    json_text: bool = False,
) -> dict[str, Any]:
    """The metadata of a field stored in column ``name`` (default: the field's name).

    ``decode`` turns the stored value into the field's; ``encode`` the field's (or, for a
    JSON column written at creation, the decoded value's) into the stored one. ``json_text``:
    the column holds JSON text, kept as text in the record and decoded on demand.
    """
    if json_text:
        encode = dumps
    return {"column": name, "decode": decode, "encode": encode, "json": json_text}


class Table(Generic[R]):
    """A table's columns, derived from the fields of its row dataclass."""

    def __init__(
        self,
        name: str,
        row: type[R],
        unread: Mapping[str, Callable[[Any], Any] | None] | None = None,
    ) -> None:
        """``unread``: columns written but not part of the record (read by their own queries),
        with their encoders."""
        self.name = name
        self.row = row
        declared = fields(row)
        self.fields = tuple(f.name for f in declared)
        self.columns = tuple(f.metadata.get("column") or f.name for f in declared)
        self.select = ", ".join(self.columns)
        self._decoders = tuple(
            (i, f.metadata["decode"]) for i, f in enumerate(declared) if f.metadata.get("decode")
        )
        self._encoders: dict[str, Callable[[Any], Any] | None] = {
            (f.metadata.get("column") or f.name): f.metadata.get("encode") for f in declared
        }
        self._encoders.update(unread or {})

    def from_row(self, values: Sequence[Any]) -> R:
        """The record of one fetched row (selected with :attr:`select`)."""
        if not self._decoders:
            return self.row(*values)
        decoded = list(values)
        for i, decode in self._decoders:
            decoded[i] = decode(decoded[i])
        return self.row(*decoded)

    def encode(self, column_name: str, value: Any) -> Any:
        encode = self._encoders[column_name]
        return value if encode is None or value is None else encode(value)

    def insert(self, values: Mapping[str, Any]) -> tuple[str, tuple[Any, ...]]:
        """``INSERT`` of the given columns (decoded values, encoded here) and its parameters."""
        unknown = set(values) - set(self._encoders)
        if unknown:
            raise KeyError(f"{self.name} has no columns {sorted(unknown)}")
        names = tuple(values)
        sql = f"INSERT INTO {self.name} ({', '.join(names)}) VALUES ({', '.join('?' * len(names))})"
        return sql, tuple(self.encode(n, values[n]) for n in names)

    def values(self, record: R) -> dict[str, Any]:
        """A record's columns as stored values' sources (field value per column name)."""
        return {c: getattr(record, f) for c, f in zip(self.columns, self.fields, strict=True)}


@dataclass(frozen=True)
class ExperimentRow:
    """An experiment's record. The vectors stay JSON text until read: a lease or a result
    needs only the scalar columns, and decoding a pendulum's 3 × 256 values every time is most
    of what such a request costs."""

    id: int
    name: str
    task: str
    method: str
    param_names_json: str = field(metadata=column("param_names", json_text=True))
    eta0_json: str = field(metadata=column("eta0", json_text=True))
    sigma0_json: str = field(metadata=column("sigma0", json_text=True))
    n_per_iteration: int
    options_json: str = field(metadata=column("options", json_text=True))
    max_iterations: int | None
    seed: int
    bounds_json: str | None = field(metadata=column("bounds", json_text=True))
    lease_seconds: float
    #: episodes an agent runs per θ, posting their mean (multi-start evaluation)
    episodes_per_theta: int
    #: short labels to find the experiment by (a JSON array)
    tags_json: str = field(metadata=column("tags", json_text=True))
    #: free text: why the experiment was run, what was seen
    note: str
    status: Status
    #: when it was archived (hidden from the default list, no leases); None: it is not
    archived_at: float | None
    iteration: int
    created_at: float
    updated_at: float

    @cached_property
    def tags(self) -> tuple[str, ...]:
        return tuple(json.loads(self.tags_json))

    @cached_property
    def param_names(self) -> tuple[str, ...]:
        return tuple(json.loads(self.param_names_json))

    @cached_property
    def eta0(self) -> tuple[float, ...]:
        return tuple(json.loads(self.eta0_json))

    @cached_property
    def sigma0(self) -> tuple[float, ...]:
        return tuple(json.loads(self.sigma0_json))

    @cached_property
    def options(self) -> dict[str, Any]:
        options: dict[str, Any] = json.loads(self.options_json)
        return options

    @cached_property
    def bounds(self) -> dict[str, Any] | None:
        bounds: dict[str, Any] | None = loads_opt(self.bounds_json)
        return bounds

    def fields(self) -> dict[str, Any]:
        """Every column by its name, JSON columns decoded: the experiment as clients see it."""
        return {
            c: json.loads(v) if isinstance(v, str) and c in EXPERIMENT_JSON_COLUMNS else v
            for c, v in EXPERIMENTS.values(self).items()
        }


@dataclass(frozen=True)
class SampleRow:
    id: int
    experiment_id: int
    iteration: int
    idx: int
    theta_json: str = field(metadata=column("theta"))
    lease_agent: str | None
    leased_at: float | None
    lease_expires_at: float | None
    lease_count: int
    ret: float | None = field(metadata=column("return"))
    agent: str | None
    answered_at: float | None
    completed_iteration: bool = field(metadata=column(decode=bool))

    @cached_property
    def theta(self) -> tuple[float, ...]:
        return tuple(json.loads(self.theta_json))


#: a tuple of numbers stored as a JSON array
_TUPLE = column(decode=_json_tuple, encode=_dumps_list)


@dataclass(frozen=True)
class UpdateRow:
    experiment_id: int
    iteration: int
    returns: tuple[float, ...] = field(metadata=_TUPLE)
    mean: float
    sd: float
    se: float
    discarded: int
    baseline: float | None
    eta: tuple[float, ...] = field(metadata=_TUPLE)
    sigma: tuple[float, ...] = field(metadata=_TUPLE)
    weights: tuple[float, ...] = field(metadata=_TUPLE)
    note: str | None
    finished_at: float


@dataclass(frozen=True)
class RejectedRow:
    id: int
    sample_id: int
    experiment_id: int
    iteration: int
    agent: str | None
    ret: float = field(metadata=column("return"))
    reason: str
    received_at: float


@dataclass(frozen=True)
class IdempotencyRow:
    """The first answer to a request sent with an ``Idempotency-Key`` (see migration 5)."""

    key: str
    route: str
    fingerprint: str
    status: int
    answer: str
    created_at: float


EXPERIMENTS = Table("experiments", ExperimentRow, {"state": dumps, "rng_state": dumps})
SAMPLES = Table("samples", SampleRow, {"metrics": dumps, "trajectory": None})
UPDATES = Table("updates", UpdateRow)
REJECTED = Table("rejected_results", RejectedRow, {"metrics": dumps})
IDEMPOTENCY = Table("idempotency", IdempotencyRow)

EXPERIMENT_JSON_COLUMNS = frozenset(
    f.metadata["column"] for f in fields(ExperimentRow) if f.metadata.get("json")
)
#: the columns an experiment's creation sets from its request (the rest the store sets)
EXPERIMENT_SPEC_COLUMNS = tuple(
    c
    for c in EXPERIMENTS.columns
    if c not in ("id", "status", "archived_at", "iteration", "created_at", "updated_at")
)
