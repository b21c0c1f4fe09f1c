"""PGPE's and NES's steps where a single factor is beyond the float range but the step is not.

Each update works in units of a power of two per parameter (:mod:`server.strategies.scaling`):
these batches are the ones where leaving θ, η or σ out of a column's scale, or applying the
learning rate after scaling back, turns a finite step into ∞ or NaN.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import pytest

from server.strategies import SearchState, UpdateInfo, get_strategy
from server.strategies.pgpe import OVERFLOW, usable


def tell(
    name: str,
    state: SearchState,
    thetas: list[list[float]],
    returns: list[float],
    raw: dict[str, Any],
) -> tuple[SearchState, UpdateInfo]:
    strategy = get_strategy(name)
    options = strategy.parse_options(raw, len(returns), state.dim)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a finite step needs no silenced overflow
        return strategy.tell(state, np.array(thetas), np.array(returns), options)


@pytest.mark.parametrize(
    ("eta", "sigma", "expected"),
    [
        (1.0, 1.0, True),
        (0.0, 1e307, True),  # 16σ = 1.6e308 still fits
        (1e308, 1e307, False),  # |η| + 16σ does not, though each does
        (-1e308, 1e307, False),
        (math.inf, 1.0, False),
        (math.inf, -math.inf, False),  # ∞ − ∞ judged without an `invalid` warning
        (math.nan, 1.0, False),
    ],
)
def test_usable_reaches_sixteen_sigma_either_side_without_a_numpy_warning(
    eta: float, sigma: float, expected: bool
) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert usable(np.array([eta]), np.array([sigma])) is expected


def test_pgpe_scales_each_column_by_its_largest_of_theta_eta_and_sigma() -> None:
    # R = (1, 3): r = (−1, 1). Per column, one of θ, η, σ exceeds the other two by > 2^512,
    # so a scale taken without it squares past the float range (T² or σ²):
    #   0: θ = (1e60, 3e60) from η = σ = 1e-100: T r = 2e60, S r = (9e120 − 1e120)/1e-100;
    #   1: η = 1e300, σ = 1, θ = (0, 1): T = −η for both, to rounding, so T r = S r = 0;
    #   2: η = 0, σ = 1e300, θ = (1, 3): T r = 2, S r = (9 − 1)/1e300 (σ² cancels: Σ r = 0).
    state = SearchState(np.array([1e-100, 1e300, 0.0]), np.array([1e-100, 1.0, 1e300]))
    thetas = [[1e60, 0.0, 1.0], [3e60, 1.0, 3.0]]
    new, info = tell("pgpe", state, thetas, [1.0, 3.0], {"alpha_eta": 0.1, "alpha_sigma": 0.01})
    assert info.note is None
    np.testing.assert_allclose(new.eta, [0.2 * 1e60, 1e300, 0.2], rtol=1e-14)
    np.testing.assert_allclose(new.sigma, [0.01 * 8e220, 1.0, 1e300], rtol=1e-14)


# R = (−1e308, 1e308), η = 0, σ = 1, θ = (−2, 2): the mean's gradient Σ r (θ − η) = 4e308 is
# beyond the float range, σ's is 0 (T² − σ² = 3 for both samples; s² − 1 the same for NES)
EXTREME = SearchState(np.zeros(1), np.ones(1))
FAR_THETAS = [[-2.0], [2.0]]
FAR_RETURNS = [-1e308, 1e308]


@pytest.mark.parametrize("name", ["pgpe", "nes"])
def test_a_rate_of_zero_keeps_the_mean_whatever_its_gradient(name: str) -> None:
    new, info = tell(name, EXTREME, FAR_THETAS, FAR_RETURNS, {"alpha_eta": 0.0})
    assert info.note is None  # not "the step overflows": a rate of 0 is no step
    np.testing.assert_array_equal(new.eta, [0.0])
    np.testing.assert_array_equal(new.sigma, [1.0])


@pytest.mark.parametrize("name", ["pgpe", "nes"])
def test_a_finite_step_of_a_gradient_beyond_the_float_range_is_taken(name: str) -> None:
    new, info = tell(name, EXTREME, FAR_THETAS, FAR_RETURNS, {"alpha_eta": 1e-3})
    assert info.note is None
    np.testing.assert_allclose(new.eta, [4e305], rtol=1e-15)  # 10⁻³ · 4e308
    np.testing.assert_array_equal(new.sigma, [1.0])
    np.testing.assert_array_equal(info.weights, FAR_RETURNS)


@pytest.mark.parametrize("name", ["pgpe", "nes"])
def test_a_step_beyond_the_float_range_is_still_refused(name: str) -> None:
    new, info = tell(name, EXTREME, FAR_THETAS, FAR_RETURNS, {"alpha_eta": 10.0})
    assert info.note == OVERFLOW
    assert new == EXTREME


@pytest.mark.parametrize("rate", [0.0, 0.3])
def test_snes_takes_a_given_sigma_rate_instead_of_its_own(rate: float) -> None:
    # by hand, η = 0, σ = 2, θ = (1, 3): s = (0.5, 1.5), rank utilities of N = 2 are (−½, ½)
    # (max(0, ln 2 − ln k) = (ln 2, 0), normalized, minus ½), so u·(s² − 1) = 1
    state = SearchState(np.zeros(1), np.array([2.0]))
    new, _ = tell("snes", state, [[1.0], [3.0]], [1.0, 3.0], {"alpha_sigma": rate})
    np.testing.assert_allclose(new.sigma, [2.0 * math.exp(0.5 * rate)], rtol=1e-15)
    np.testing.assert_allclose(new.eta, [2.0 * 0.5], rtol=1e-15)  # α_η = 1: σ·u·s = 2·½
