"""The collapse guards at their edges (server/strategies/trust.py): tempering's τ and the KL
bound's α found to the bisection's resolution, a guard exactly at its bound left alone, weights of
any magnitude, and the KL's mean term for offsets other than one σ₀."""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.strategies.trust import bounded_step, effective_number, gaussian_kl, temper

#: 50 halvings of [0, 1]: the bisections' resolution
STEP = 2.0**-50


def test_the_kl_mean_term_is_the_squared_offset_in_units_of_sigma0() -> None:
    eta, sigma = np.array([-3.0, 0.5]), np.array([2.0, 1.0])
    eta0, sigma0 = np.array([0.0, 0.0]), np.array([2.0, 0.25])
    # (−3/2)² = 2.25 with σ = σ₀; 0.5/0.25 = 2 → 4 with σ/σ₀ = 4
    first = 0.5 * 2.25
    second = -math.log(4.0) + 0.5 * (16.0 + 4.0) - 0.5
    assert gaussian_kl(eta, sigma, eta0, sigma0) == pytest.approx(first + second, rel=1e-14)


def _tempered_mass(weights: np.ndarray, tau: float) -> float:
    """n_eff of w^τ, computed independently of temper()."""
    positive = weights[weights > 0]
    return effective_number(positive**tau)


def test_tau_is_the_largest_that_keeps_min_kept() -> None:
    w = np.array([100.0, 1.0, 1.0, 0.5, 0.0])
    p, tau = temper(w, 3.0)
    assert 0.0 < tau < 1.0
    assert effective_number(p) >= 3.0
    # n_eff is flat to rounding within 2⁻⁵⁰ of its root: checked a billionth further on
    assert _tempered_mass(w, tau + 1e-9) < 3.0
    np.testing.assert_allclose(p[:4], w[:4] ** tau / np.sum(w[:4] ** tau), rtol=1e-12)
    assert p[4] == 0.0


@pytest.mark.parametrize("magnitude", [1e-300, 1.0, 1e300])
def test_tempering_is_the_same_for_weights_of_any_magnitude(magnitude: float) -> None:
    w = np.array([100.0, 1.0, 1.0, 0.5])
    p, tau = temper(w * magnitude / 100.0, 3.0)
    reference, tau_1 = temper(w, 3.0)
    assert tau == pytest.approx(tau_1, abs=4 * STEP)
    np.testing.assert_allclose(p, reference, rtol=1e-9)


def test_weights_already_worth_min_kept_are_not_tempered() -> None:
    # four equal weights are worth exactly 4 samples: at the bound, τ stays 1
    p, tau = temper(np.full(4, 2.0), 4.0)
    assert tau == 1.0
    np.testing.assert_array_equal(p, np.full(4, 0.25))


def test_fewer_weighted_samples_than_min_kept_end_up_equal() -> None:
    p, tau = temper(np.array([5.0, 1.0, 0.0]), 3.0)
    assert tau == 0.0
    np.testing.assert_array_equal(p, [0.5, 0.5, 0.0])


def test_no_weight_at_all_stays_none() -> None:
    p, tau = temper(np.zeros(3), 2.0)
    assert tau == 1.0
    np.testing.assert_array_equal(p, np.zeros(3))


def test_alpha_is_the_largest_within_the_bound_to_the_bisections_resolution() -> None:
    eta, sigma = np.array([0.0, 1.0]), np.array([1.0, 2.0])
    eta_fit, sigma_fit = np.array([3.0, 1.0]), np.array([0.5, 2.0])
    _, _, alpha = bounded_step(eta, sigma, eta_fit, sigma_fit, 0.1)

    def kl(a: float) -> float:
        return gaussian_kl(eta + a * (eta_fit - eta), sigma + a * (sigma_fit - sigma), eta, sigma)

    assert kl(alpha) <= 0.2 < kl(alpha + STEP)


def test_a_step_within_the_bound_is_taken_whole_even_if_twice_it_is_not() -> None:
    eta, sigma = np.array([0.0]), np.array([1.0])
    eta_fit, sigma_fit = np.array([0.4]), np.array([1.0])
    # KL of the whole step 0.08 ≤ 0.1; twice the step's would be 0.32
    assert gaussian_kl(eta_fit, sigma_fit, eta, sigma) == pytest.approx(0.08, rel=1e-14)
    assert bounded_step(eta, sigma, eta_fit, sigma_fit, 0.1) == (eta_fit, sigma_fit, 1.0)
    # exactly at the bound it is taken whole too
    exact = gaussian_kl(eta_fit, sigma_fit, eta, sigma)
    assert bounded_step(eta, sigma, eta_fit, sigma_fit, exact)[2] == 1.0


def test_a_fit_with_a_collapsed_sigma_stops_before_it() -> None:
    # σ_fit = 0 has infinite KL: the step stops where the bound is met, σ' > 0
    eta, sigma = np.array([0.0]), np.array([1.0])
    new_eta, new_sigma, alpha = bounded_step(eta, sigma, np.array([0.0]), np.array([0.0]), 0.1)
    assert 0.0 < alpha < 1.0
    assert new_sigma[0] == pytest.approx(1.0 - alpha, rel=1e-15) and new_eta[0] == 0.0
    assert gaussian_kl(new_eta, new_sigma, eta, sigma) == pytest.approx(0.1, rel=1e-9)
