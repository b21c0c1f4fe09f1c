"""CMA-ES's refusals word for word (server/strategies/cma_es.py): a popsize other than N, and
a sample count that is not a positive integer; one sample is a valid request."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from server.strategies import get_strategy


def test_a_popsize_other_than_n_is_refused_with_the_value_given() -> None:
    strategy = get_strategy("cma-es")
    with pytest.raises(ValueError) as refused:
        strategy.parse_options({"popsize": 7}, 20, 3)
    assert str(refused.value) == (
        "option 'popsize' is the number of samples per iteration and must equal "
        "n_per_iteration (20), got 7"
    )


def _started() -> tuple[Any, Any, Any]:
    strategy = get_strategy("cma-es")
    options = strategy.parse_options({}, 5, 2)
    state = strategy.init(np.zeros(2), np.ones(2), options, np.random.default_rng(0))
    return strategy, options, state


def test_one_sample_may_be_asked_for() -> None:
    strategy, options, state = _started()
    one = strategy.ask(state, np.random.default_rng(3), 1, options)
    assert one.shape == (1, 2)
    # the library's first draw: m + σ_step · B D z with C = I, so θ = z
    np.testing.assert_allclose(one[0], np.random.default_rng(3).standard_normal(2), rtol=1e-15)


@pytest.mark.parametrize("n", [0, -1, True, 2.5, np.int64(0)])
def test_a_sample_count_that_is_not_a_positive_integer_is_refused(n: Any) -> None:
    strategy, options, state = _started()
    with pytest.raises(ValueError) as refused:
        strategy.ask(state, np.random.default_rng(3), n, options)
    assert str(refused.value) == f"n must be a positive integer, got {n!r}"
