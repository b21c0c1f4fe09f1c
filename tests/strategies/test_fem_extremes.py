"""FEM's online steps where one of θ, η, σ or the σ floor exceeds the others by far more than
the square root of the float range, against the same steps in 50-digit decimals.

FEM squares deviations and SDs in units of 2ᵉ per parameter, e taken over all four
(:mod:`server.strategies.scaling`): a scale that leaves out the largest of them squares past
the float range, and σ comes back as ∞ clipped to the largest float.
"""

from __future__ import annotations

import warnings
from decimal import Decimal, localcontext

import numpy as np
import pytest

from server.strategies import SearchState, get_strategy
from server.strategies.fem import window_utility

RETURNS = [1.0, 3.0]  # the first sample sees a window of one (u = 1), the second ranks first


def reference(
    eta: float, sigma: float, thetas: list[float], floor: float, gamma: float
) -> tuple[float, float]:
    """The module docstring's steps 1-4 for one parameter, in decimals (no overflow)."""
    with localcontext() as ctx:
        ctx.prec = 50
        mean, variance = Decimal(eta), Decimal(sigma) ** 2
        floor_variance = Decimal(floor) ** 2
        for n, theta in enumerate(thetas):
            step = Decimal(gamma) * Decimal(window_utility(np.array(RETURNS[: n + 1])))
            deviation = Decimal(theta) - mean
            mean += step * deviation
            variance = max((1 - step) * variance + step * deviation**2, floor_variance)
        return float(mean), float(max(variance.sqrt(), Decimal(floor)))


@pytest.mark.parametrize(
    ("eta", "sigma", "thetas", "floor"),
    [
        (1.0, 1.0, [1e200, 3e200], 0.0),  # θ the largest
        (1e300, 1.0, [0.0, 1.0], 0.0),  # η
        (0.0, 1e300, [1.0, 3.0], 0.0),  # σ
        (0.0, 1.0, [1.0, 3.0], 1e300),  # the floor
    ],
)
def test_fem_scales_each_parameter_by_its_largest_of_theta_eta_sigma_and_floor(
    eta: float, sigma: float, thetas: list[float], floor: float
) -> None:
    strategy = get_strategy("fem")
    options = strategy.parse_options({"sigma_floor": floor}, 2, 1)
    state = SearchState(np.array([eta]), np.array([sigma]), {"recent_returns": []})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new, info = strategy.tell(state, np.array(thetas)[:, None], np.array(RETURNS), options)
    np.testing.assert_array_equal(info.weights, [1.0, 1.0])
    expected_eta, expected_sigma = reference(eta, sigma, thetas, floor, options.forgetting)
    np.testing.assert_allclose(new.eta, [expected_eta], rtol=1e-14)
    np.testing.assert_allclose(new.sigma, [expected_sigma], rtol=1e-14)
