"""The guards against σ's collapse (server/strategies/trust.py) on closed forms: the effective
number, the KL of separable Gaussians, and the step shortened to the KL bound along its line."""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.strategies.trust import bounded_step, effective_number, gaussian_kl


def test_the_effective_number_of_weights() -> None:
    assert effective_number(np.array([1.0, 1.0, 2.0])) == pytest.approx(8 / 3, rel=1e-15)
    assert effective_number(np.zeros(3)) == 0.0  # no weight at all: worth no sample


def test_the_kl_of_separable_gaussians_is_the_sum_of_each_parameters() -> None:
    eta, sigma = np.array([1.0, 3.0]), np.array([2.0, 0.5])
    eta0, sigma0 = np.array([0.0, 1.0]), np.array([1.0, 2.0])
    # KL(N(η, σ²) ‖ N(η₀, σ₀²)) = −ln(σ/σ₀) + ((σ/σ₀)² + ((η − η₀)/σ₀)²)/2 − 1/2
    first = -math.log(2.0) + 0.5 * (4.0 + 1.0) - 0.5
    second = -math.log(0.25) + 0.5 * (0.0625 + 1.0) - 0.5
    assert gaussian_kl(eta, sigma, eta0, sigma0) == pytest.approx(first + second, rel=1e-14)
    assert gaussian_kl(eta0, sigma0, eta0, sigma0) == 0.0


def test_a_step_beyond_the_bound_stops_on_its_line_where_the_kl_meets_it() -> None:
    eta, sigma = np.array([0.0, 1.0]), np.array([1.0, 2.0])
    eta_fit, sigma_fit = np.array([3.0, 1.0]), np.array([0.5, 2.0])
    new_eta, new_sigma, alpha = bounded_step(eta, sigma, eta_fit, sigma_fit, 0.1)
    assert 0.0 < alpha < 1.0
    np.testing.assert_allclose(new_eta, eta + alpha * (eta_fit - eta), rtol=1e-15)
    np.testing.assert_allclose(new_sigma, sigma + alpha * (sigma_fit - sigma), rtol=1e-15)
    assert gaussian_kl(new_eta, new_sigma, eta, sigma) == pytest.approx(0.1 * 2, rel=1e-9)


def test_a_step_within_the_bound_or_from_a_zero_sigma_is_taken_whole() -> None:
    eta, sigma = np.array([0.0]), np.array([1.0])
    near = (np.array([0.01]), np.array([0.99]))
    assert bounded_step(eta, sigma, *near, 0.1) == (near[0], near[1], 1.0)
    fit = (np.array([5.0]), np.array([0.1]))
    assert bounded_step(eta, np.array([0.0]), *fit, 0.1) == (fit[0], fit[1], 1.0)
