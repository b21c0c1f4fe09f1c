"""EPHE's updates where the returns or a constant baseline are near the float limit, and the
default rank of the fixed baseline in small batches.

The EM update works on the returns and the baseline in units of 2ᵉ (:mod:`scaling`), e taken
over both: these are the batches where a scale from fewer of them overflows (a sum of returns
near 1e308, R − b with b = −1e308).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pytest

from server.strategies import SearchState, UpdateInfo, get_strategy

START = SearchState(np.zeros(1), np.ones(1))


def tell(name: str, returns: list[float], raw: dict[str, Any]) -> tuple[SearchState, UpdateInfo]:
    strategy = get_strategy(name)
    options = strategy.parse_options(raw, len(returns), 1)
    thetas = np.arange(len(returns), dtype=np.float64)[:, None]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing here needs a silenced overflow
        return strategy.tell(START, thetas, np.array(returns), options)


def test_the_mean_of_returns_near_the_float_limit_is_the_baseline() -> None:
    # b = 1e308/3: the two 1e308 samples share the weight; R − R₁ = −2e308 is not a float
    new, info = tell("ephe-ab-mean", [1e308, -1e308, 1e308], {})
    assert info.baseline == pytest.approx(1e308 / 3, rel=1e-15)
    np.testing.assert_array_equal(info.weights, [0.5, 0.0, 0.5])
    np.testing.assert_array_equal(new.eta, [1.0])  # θ = (0, 1, 2)
    assert info.note is None


def test_a_constant_baseline_far_below_small_returns_weighs_them_equally() -> None:
    # R − b = 1e308 + R for both (equal in floats): their sum 2e308 is not a float
    new, info = tell("ephe-fixed", [0.25, 0.5], {"baseline": -1e308})
    assert info.baseline == -1e308
    np.testing.assert_array_equal(info.weights, [0.5, 0.5])
    np.testing.assert_array_equal(new.eta, [0.5])
    np.testing.assert_array_equal(new.sigma, [0.5])
    assert info.note is None


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6, 7])
def test_a_null_keep_in_a_small_batch_is_the_second_best_at_least(n: int) -> None:
    # keep = max(2, N // 2): the 2nd best of 1..N below N = 6, the 3rd at N = 6 and 7
    returns = [float(r) for r in range(1, n + 1)]
    _, info = tell("ephe-fixed", returns, {"keep": None})
    assert info.baseline == float(n + 1 - max(2, n // 2))
