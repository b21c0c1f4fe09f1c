"""What every method's options promise: parsed once, complete, idempotent, refused by name."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from server.strategies import METHODS, get_strategy
from tests.strategies.test_strategy_contract import GRADIENT_METHODS, minimum_n


@pytest.mark.parametrize("name", METHODS)
def test_parsed_options_are_complete_json_and_idempotent(name: str) -> None:
    strategy = get_strategy(name)
    options = strategy.parse_options({}, 20, 4)
    parsed = options.to_json()
    assert "sigma_floor" in parsed
    assert json.loads(json.dumps(parsed)) == parsed
    assert strategy.parse_options(parsed, 20, 4) == options
    expected_floor = 1e-6 if name in GRADIENT_METHODS else 0.0
    assert parsed["sigma_floor"] == expected_floor


@pytest.mark.parametrize("name", METHODS)
def test_unknown_options_are_named_with_the_known_ones(name: str) -> None:
    strategy = get_strategy(name)
    known = list(strategy.parse_options({}, 20, 3).to_json())
    with pytest.raises(ValueError) as excinfo:
        strategy.parse_options({"learning_rate": 0.1}, 20, 3)
    message = str(excinfo.value)
    assert "'learning_rate'" in message and name in message
    assert all(key in message for key in known)


def test_k_out_of_range_message() -> None:
    with pytest.raises(ValueError) as excinfo:
        get_strategy("ephe-k").parse_options({"k": 30}, 20, 3)
    assert str(excinfo.value) == (
        "option 'k' must be an integer in 1..20 (n_per_iteration), got 30"
    )


def test_k_defaults_to_the_papers_ten_capped_at_n() -> None:
    for name in ("ephe-k", "ephe-cw", "ephe-rw"):
        assert get_strategy(name).parse_options({}, 20, 3).k == 10
        assert get_strategy(name).parse_options({}, 6, 3).k == 6
    assert get_strategy("ephe-rw").parse_options({"k": None}, 20, 3).k is None


INVALID: dict[str, list[Any]] = {
    "k": [0, 21, 2.5, "10", True, None],
    "keep": [1, 21, 3.0, "half", False],
    "m": [-0.5, "1", float("nan"), None, True],
    "epsilon": [0.0, -0.1, float("inf"), "0.1", None],
    "alpha_eta": [-1e-3, "1e-3", None, float("nan")],
    "alpha_sigma": [-1e-4, [1e-4], None],
    "utilities": ["ranked", 1, None],
    "forgetting": [0.0, 1.5, -0.1, "0.1", None],
    "window": [1, 0, 20.5, None],
    "popsize": [19, 21, "20", True, 20.0],
    "baseline": ["1", float("nan"), True, [1.0]],
    "sigma_floor": [-1.0, "0", None, float("inf")],
    "history": [-1, 51, 2.0, None],
    "min_kept": [0.5, "3", None, float("nan")],
    "kl_bound": [0.0, -1.0, "0.5"],
    "sigma_floor_ratio": [-0.1, 1.5, None],
    "sampling": ["antithetic", True, None],
    "k_sigma": [0, 21, 2.5, "10", True],
    "sigma_rate": [0.0, -0.5, 1.5, "0.5", None, float("nan")],
}

CASES = [
    (name, option, value)
    for name in METHODS
    for option in get_strategy(name).parse_options({}, 20, 3).to_json()
    for value in INVALID.get(option, [])
    # null = all N for ephe-rw's k, SNES's own rate for snes's alpha_sigma
    if not (
        value is None
        and (name, option) in (("ephe-rw", "k"), ("ephe-iw-rw", "k"), ("snes", "alpha_sigma"))
    )
]


@pytest.mark.parametrize(("name", "option", "value"), CASES)
def test_invalid_option_values_are_refused_by_name(name: str, option: str, value: Any) -> None:
    with pytest.raises(ValueError, match=f"'{option}'"):
        get_strategy(name).parse_options({option: value}, 20, 3)


def test_gradient_methods_refuse_a_zero_sigma_floor() -> None:
    for name in GRADIENT_METHODS:
        with pytest.raises(ValueError, match="divides by σ"):
            get_strategy(name).parse_options({"sigma_floor": 0.0}, 20, 3)


@pytest.mark.parametrize("name", METHODS)
def test_batch_sizes_below_the_minimum_are_refused(name: str) -> None:
    with pytest.raises(ValueError, match="n_per_iteration"):
        get_strategy(name).parse_options({}, minimum_n(name) - 1, 3)
    with pytest.raises(ValueError, match="number of parameters"):
        get_strategy(name).parse_options({}, 20, 0)


def _finite_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and np.isfinite(value)


def _integer(value: Any) -> bool:
    return type(value) is int


def _positive(v: Any) -> bool:
    return _finite_number(v) and v > 0


#: which values each option takes, restated from docs/methods.md: (name, value, N) -> taken
RULES: dict[str, Callable[[str, Any, int], bool]] = {
    "k": lambda name, v, n: (
        (v is None and name in ("ephe-rw", "ephe-iw-rw")) or (_integer(v) and 1 <= v <= n)
    ),
    "keep": lambda name, v, n: v is None or (_integer(v) and 2 <= v <= n),
    "baseline": lambda name, v, n: v is None or _finite_number(v),
    "m": lambda name, v, n: _finite_number(v) and v >= 0,
    "alpha_eta": lambda name, v, n: _finite_number(v) and v >= 0,
    "alpha_sigma": lambda name, v, n: (
        (name == "snes" and v is None) or (_finite_number(v) and v >= 0)
    ),
    "epsilon": lambda name, v, n: _positive(v),
    "forgetting": lambda name, v, n: _finite_number(v) and 0 < v <= 1,
    "window": lambda name, v, n: _integer(v) and v >= 2,
    "utilities": lambda name, v, n: v in ("raw", "rank"),
    "popsize": lambda name, v, n: _integer(v) and v == n,
    "sigma_floor": lambda name, v, n: (
        _positive(v) if name in GRADIENT_METHODS else (_finite_number(v) and v >= 0)
    ),
    "history": lambda name, v, n: _integer(v) and 0 <= v <= 50,
    "min_kept": lambda name, v, n: _finite_number(v) and v >= 1,
    "kl_bound": lambda name, v, n: v is None or _positive(v),
    "sigma_floor_ratio": lambda name, v, n: _finite_number(v) and 0 <= v <= 1,
    "sampling": lambda name, v, n: v in ("independent", "mirrored"),
    "k_sigma": lambda name, v, n: v is None or (_integer(v) and 1 <= v <= n),
    "sigma_rate": lambda name, v, n: _finite_number(v) and 0 < v <= 1,
}


def accepted(name: str, option: str, value: Any, n: int) -> bool:
    """Whether ``name`` takes ``value`` for ``option`` at N = ``n``."""
    return bool(RULES[option](name, value, n))


JSON_VALUES = st.one_of(
    st.integers(-3, 35),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.none(),
    st.sampled_from(["raw", "rank", "10", "", "mirrored", "independent"]),
    st.lists(st.integers(0, 3), max_size=2),
)


@pytest.mark.parametrize("name", METHODS)
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_option_validation_accepts_exactly_the_documented_values(
    name: str, data: st.DataObject
) -> None:
    n = data.draw(st.integers(minimum_n(name), 30), label="N")
    strategy = get_strategy(name)
    option = data.draw(
        st.sampled_from(sorted(strategy.parse_options({}, n, 2).to_json())), label="option"
    )
    value = data.draw(JSON_VALUES, label="value")
    if accepted(name, option, value, n):
        options = strategy.parse_options({option: value}, n, 2)
        parsed = options.to_json()
        if value is not None:
            assert parsed[option] == value
        assert strategy.parse_options(parsed, n, 2) == options
    else:
        with pytest.raises(ValueError, match=f"'{option}'"):
            strategy.parse_options({option: value}, n, 2)
