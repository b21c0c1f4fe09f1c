"""The value types a request's fields are checked as at the door: finite numbers, integers in
decimal digits, text UTF-8 can store, free-form JSON without NaN or absurd nesting, and the
limits that bound what one request may carry."""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import AfterValidator, BeforeValidator, Field, ValidationInfo
from pydantic_core import PydanticCustomError

from ephe.contract.labels import MAX_NOTE_CHARS, MAX_TAGS, TAG_PATTERN

MAX_PARAMS = 10_000
MAX_SAMPLES_PER_ITERATION = 10_000
#: multi-start evaluation: a θ's episodes (the approach task has four starts)
MAX_EPISODES_PER_THETA = 100
MAX_THETA_VALUES_PER_ITERATION = 2_000_000
MAX_JSON_DEPTH = 32
#: the largest id (experiment, sample, iteration, cursor) a request may name
MAX_ID = 2**62
#: the validation error type of a part over its size limit (answered 413, not 422)
TOO_LARGE = "too_large"


def _utf8(text: str) -> str:
    """Refuse a string UTF-8 cannot store: JSON's ``"\\ud800"`` decodes to a lone surrogate."""
    if not text.isascii():
        try:
            text.encode()
        except UnicodeEncodeError:
            raise ValueError(
                "contains a lone UTF-16 surrogate (an escape like \\ud800 without its pair), "
                "which is no character; send the text as UTF-8"
            ) from None
    return text


def _digits(value: Any) -> Any:
    """A path or query integer is written in decimal digits: ``1.0``, ``1_000``, `` 1`` are not."""
    if isinstance(value, str) and not (value.isascii() and value.isdigit()):
        raise ValueError("must be an integer written in decimal digits")
    return value


#: an integer in a path or query string, strictly in digits
DigitsInt = Annotated[int, BeforeValidator(_digits)]
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Text = Annotated[str, AfterValidator(_utf8)]
AgentName = Annotated[Text, Field(min_length=1, max_length=128)]
Tag = Annotated[str, Field(pattern=TAG_PATTERN, description="letters, digits, _ . : / + -")]


def _unique(tags: list[str]) -> list[str]:
    if len(set(tags)) != len(tags):
        raise ValueError("tags must be unique")
    return tags


Tags = Annotated[
    list[Tag],
    Field(max_length=MAX_TAGS, description=f"at most {MAX_TAGS} short labels, unique"),
    AfterValidator(_unique),
]
Note = Annotated[Text, Field(max_length=MAX_NOTE_CHARS, description="free text")]


def _check_json(value: Any, depth: int = 0) -> int:
    """Reject NaN/inf, unstorable text and absurd nesting anywhere in free-form JSON; the
    number of values in it."""
    if depth > MAX_JSON_DEPTH:
        raise ValueError(f"nested deeper than {MAX_JSON_DEPTH} levels")
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError("contains a NaN or infinite number; JSON numbers must be finite")
    if isinstance(value, str):
        _utf8(value)
    elif isinstance(value, dict):
        for k in value:
            _utf8(k)
        return sum(_check_json(v, depth + 1) for v in value.values()) + 1
    elif isinstance(value, list):
        return sum(_check_json(v, depth + 1) for v in value) + 1
    return 1


def _finite_json(value: Any) -> Any:
    _check_json(value)
    return value


def _bounded_trajectory(value: Any, info: ValidationInfo) -> Any:
    """A trajectory whose JSON cannot fit the limit is refused before anything encodes it:
    each of its n values takes at least 2 bytes (itself and a separator)."""
    count = _check_json(value)
    limit = (info.context or {}).get("max_trajectory_bytes")
    if limit is not None and 2 * count - 1 > limit:
        raise PydanticCustomError(
            TOO_LARGE,
            "the trajectory has {count} values, at least {least} bytes as JSON; the limit is "
            "{limit} bytes: decimate it",
            {"count": count, "least": 2 * count - 1, "limit": limit},
        )
    return value


FreeJSON = Annotated[dict[str, Any], AfterValidator(_finite_json)]
#: a trajectory: free-form JSON, and with ``max_trajectory_bytes`` in the validation context,
#: refused as too large (error type :data:`TOO_LARGE`) when it cannot fit
TrajectoryJSON = Annotated[dict[str, Any], AfterValidator(_bounded_trajectory)]
