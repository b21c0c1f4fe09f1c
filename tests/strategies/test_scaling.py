"""The power-of-two scaling every update works in (server/strategies/scaling.py), on values
whose exponents are known: frexp's convention |x| < 2ᵉ, the exact scaling, the saturation."""

from __future__ import annotations

import warnings

import numpy as np

from server.strategies.scaling import (
    LARGEST,
    SCALED_LIMIT,
    bounded,
    column_exponents,
    down,
    exponent,
    up,
)


def test_the_exponent_is_the_smallest_power_of_two_above_every_value() -> None:
    assert exponent(0.25) == -1  # 0.25 = 0.5 · 2⁻¹
    assert exponent(1.0) == 1  # |x| < 2ᵉ, strictly
    assert exponent(0.5, np.array([-3.0, 0.1])) == 2
    # nothing, zeros, or an empty batch: 0 (no scaling)
    assert exponent() == 0
    assert exponent(np.zeros(3)) == 0
    assert exponent(np.array([]), 0.0) == 0


def test_column_exponents_are_per_parameter_over_every_array() -> None:
    thetas = np.array([[0.25, -3.0], [0.1, 1.0]])
    eta = np.array([0.5, 0.0])
    np.testing.assert_array_equal(column_exponents(thetas, eta), [0, 2])


def test_down_and_up_are_exact_in_float64_whatever_the_input_precision() -> None:
    x = np.array([0.1, -3.0], dtype=np.float32)
    d = down(x, 3)
    assert d.dtype == np.float64
    np.testing.assert_array_equal(d, x.astype(np.float64) / 8)
    u = up(x, 3)
    assert u.dtype == np.float64
    np.testing.assert_array_equal(u, x.astype(np.float64) * 8)


def test_up_saturates_at_the_largest_float_without_a_warning() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(up(np.array([1.5, -1.5]), 1024), [LARGEST, -LARGEST])


def test_bounded_keeps_a_scaled_value_within_its_limit_on_both_sides() -> None:
    assert bounded(0.5) == 0.5
    assert bounded(1e300) == SCALED_LIMIT
    assert bounded(-1e300) == -SCALED_LIMIT
