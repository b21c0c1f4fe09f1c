"""The importance-weighted reuse methods against closed forms and their batch counterparts."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from server.strategies import SearchState, get_strategy
from server.strategies.base import Array
from server.strategies.reuse import importance_weights
from server.strategies.trust import bounded_step, effective_number, gaussian_kl, temper

#: every guard off, no history: each reuse method must be its batch method
PLAIN = {"history": 0, "min_kept": 1.0, "sigma_floor_ratio": 0.0}
PAIRS = [
    ("ephe-iw-ab-mean", "ephe-ab-mean"),
    ("ephe-iw-k", "ephe-k"),
    ("ephe-iw-cw", "ephe-cw"),
    ("ephe-iw-fixed", "ephe-fixed"),
    ("ephe-iw-rw", "ephe-rw"),
    ("ephe-cw-mirrored", "ephe-cw"),
]


def _batch(seed: int, n: int = 20, dim: int = 4) -> tuple[SearchState, Array, Array]:
    rng = np.random.default_rng(seed)
    state = SearchState(rng.normal(size=dim), rng.uniform(0.5, 2.0, dim))
    thetas = state.eta + state.sigma * rng.standard_normal((n, dim))
    returns = np.exp(-np.sum(thetas**2, axis=1) / 8.0) + rng.uniform(0, 0.01, n)
    return state, thetas, returns


@pytest.mark.parametrize(("ours", "theirs"), PAIRS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_without_history_or_guards_each_is_its_batch_method(
    ours: str, theirs: str, seed: int
) -> None:
    state, thetas, returns = _batch(seed)
    a, b = get_strategy(ours), get_strategy(theirs)
    opts_a = a.parse_options(PLAIN, 20, 4)
    opts_b = b.parse_options({}, 20, 4)
    new_a, info_a = a.tell(SearchState(state.eta, state.sigma, {}), thetas, returns, opts_a)
    new_b, info_b = b.tell(state, thetas, returns, opts_b)
    tol = 1e-7 if theirs == "ephe-rw" else 1e-12  # two runs of a bounded scalar minimizer
    np.testing.assert_allclose(new_a.eta, new_b.eta, rtol=tol, atol=tol)
    np.testing.assert_allclose(new_a.sigma, new_b.sigma, rtol=tol, atol=tol)
    np.testing.assert_allclose(info_a.weights, info_b.weights, rtol=tol, atol=tol)
    assert info_a.discarded == info_b.discarded
    assert (info_a.baseline is None) == (info_b.baseline is None)
    if info_b.baseline is not None:
        assert info_a.baseline == pytest.approx(info_b.baseline, rel=1e-12)


def test_importance_ratio_is_the_density_ratio() -> None:
    """One stored sample: r = N(θ|η,σ)/N(θ|η_j,σ_j), then v scaled to Σ v = N."""
    entry = {"eta": [1.0], "sigma": [1.2], "thetas": [[0.5]], "returns": [1.0]}
    state = SearchState([0.0], [1.0], {"history": [entry]})
    current = np.array([[0.0], [0.2]])
    pool, returns, v, _ = importance_weights(state, current, np.array([2.0, 3.0]))
    ratio = (np.exp(-0.5 * 0.5**2) / 1.0) / (np.exp(-0.5 * (0.5 - 1.0) ** 2 / 1.44) / 1.2)
    assert ratio < np.sqrt(3)  # not truncated
    expected = np.array([1.0, 1.0, ratio])
    np.testing.assert_allclose(v, 2 * expected / expected.sum(), rtol=1e-12)
    np.testing.assert_array_equal(pool[:, 0], [0.0, 0.2, 0.5])
    np.testing.assert_array_equal(returns, [2.0, 3.0, 1.0])


def test_a_stale_sample_counts_at_most_root_m_current_ones() -> None:
    far = {"eta": [10.0], "sigma": [0.1], "thetas": [[0.0]], "returns": [5.0]}
    state = SearchState([0.0], [1.0], {"history": [far]})
    _, _, v, ess = importance_weights(state, np.array([[0.1], [-0.1], [0.3]]), np.ones(3))
    # its raw ratio is e^5000; truncated it weighs √4 = 2 current samples
    np.testing.assert_allclose(v, 3 * np.array([1, 1, 1, 2]) / 5, rtol=1e-12)
    assert ess == pytest.approx(25 / 7)


def test_unchanged_distribution_pools_like_one_big_batch() -> None:
    """Same η, σ: every v = N / M, and AB-mean's baseline is the mean over both batches."""
    state, thetas, returns = _batch(5)
    old_thetas, old_returns = thetas[:10] + 0.01, returns[:10] * 0.5
    entry = {
        "eta": state.eta.tolist(),
        "sigma": state.sigma.tolist(),
        "thetas": old_thetas.tolist(),
        "returns": old_returns.tolist(),
    }
    strategy = get_strategy("ephe-iw-ab-mean")
    options = strategy.parse_options({"min_kept": 1.0, "sigma_floor_ratio": 0.0}, 20, 4)
    start = SearchState(state.eta, state.sigma, {"history": [entry], "sigma0": [1.0] * 4})
    new, info = strategy.tell(start, thetas, returns, options)
    all_returns = np.concatenate([returns, old_returns])
    baseline = all_returns.mean()
    assert info.baseline == pytest.approx(baseline, rel=1e-12)
    w = np.maximum(0.0, all_returns - baseline)
    p = w / w.sum()
    pool = np.concatenate([thetas, old_thetas])
    eta = p @ pool
    np.testing.assert_allclose(new.eta, eta, rtol=1e-10)
    np.testing.assert_allclose(new.sigma, np.sqrt(p @ (pool - eta) ** 2), rtol=1e-10)
    np.testing.assert_allclose(info.weights, p[:20], rtol=1e-10)
    assert info.discarded == int(np.count_nonzero(p[:20] == 0))
    assert "reused 10 samples" in (info.note or "")


def test_one_sample_above_the_mean_no_longer_collapses_sigma() -> None:
    strategy = get_strategy("ephe-iw-ab-mean")
    options = strategy.parse_options({"history": 0}, 20, 2)
    state = strategy.init(np.zeros(2), np.ones(2), options, np.random.default_rng(0))
    thetas = np.random.default_rng(1).standard_normal((20, 2))
    returns = np.linspace(1.0, 2.0, 20)
    returns[3] = 100.0  # EPHE-AB-mean: σ' = 0
    new, info = strategy.tell(state, thetas, returns, options)
    assert effective_number(info.weights) >= options.min_kept - 1e-9
    assert np.all(new.sigma > 0.05)


def test_history_is_kept_for_h_iterations_only() -> None:
    strategy = get_strategy("ephe-iw-cw")
    options = strategy.parse_options({"history": 2}, 10, 3)
    rng = np.random.default_rng(3)
    state = strategy.init(np.zeros(3), np.ones(3), options, rng)
    for it in range(4):
        thetas = strategy.ask(state, rng, 10, options)
        state, info = strategy.tell(state, thetas, -np.sum(thetas**2, axis=1), options)
        assert len(state.memory["history"]) == min(it + 1, 2)
        assert f"reused {10 * min(it, 2)} samples" in (info.note or "")
    assert SearchState.from_json(state.to_json()) == state


def test_tempering_reaches_the_effective_number() -> None:
    w = np.array([100.0, 1.0, 1.0, 0.5, 0.0])
    p, tau = temper(w, 3.0)
    assert 0 < tau < 1
    assert effective_number(p) == pytest.approx(3.0, rel=1e-6)
    assert p[4] == 0 and p.sum() == pytest.approx(1.0)
    same, one = temper(np.ones(4), 3.0)
    assert one == 1.0 and np.allclose(same, 0.25)


def test_kl_bound_shortens_the_step_to_the_bound() -> None:
    eta, sigma = np.zeros(3), np.ones(3)
    eta_fit, sigma_fit = np.full(3, 2.0), np.full(3, 0.01)
    new_eta, new_sigma, alpha = bounded_step(eta, sigma, eta_fit, sigma_fit, 0.2)
    assert 0 < alpha < 1
    assert gaussian_kl(new_eta, new_sigma, eta, sigma) == pytest.approx(0.6, rel=1e-6)
    small: Any = bounded_step(eta, sigma, eta + 0.01, sigma, 0.2)
    assert small[2] == 1.0


@pytest.mark.parametrize("n", [1, 2, 5, 20])
@pytest.mark.parametrize(
    ("name", "raw"), [("ephe-iw-ab-mean", {"sampling": "mirrored"}), ("ephe-cw-mirrored", {})]
)
def test_mirrored_sampling_draws_antithetic_pairs(n: int, name: str, raw: dict[str, Any]) -> None:
    strategy = get_strategy(name)
    options = strategy.parse_options(raw, 20, 3)
    state = SearchState(np.array([1.0, -2.0, 0.5]), np.array([0.5, 2.0, 1.0]))
    thetas = strategy.ask(state, np.random.default_rng(4), n, options)
    half = (n + 1) // 2
    z = np.random.default_rng(4).standard_normal((half, 3))
    assert thetas.shape == (n, 3)
    np.testing.assert_array_equal(thetas[:half], state.eta + state.sigma * z)
    # row half + i is row i mirrored through η: θ + θ' = 2η (the odd batch's last alone)
    pair_sums = thetas[half:] + thetas[: n - half]
    np.testing.assert_allclose(pair_sums, np.tile(2 * state.eta, (n - half, 1)), atol=1e-15)


@pytest.mark.parametrize(("n", "k"), [(2, 1), (5, 2), (10, 5), (20, 10), (40, 20)])
def test_cw_mirrored_keeps_the_better_half_at_every_batch_size(n: int, k: int) -> None:
    """K = N // 2 (CMA-ES's μ for λ = N): at N = 10 the worst 5 get nothing, where EPHE-CW's
    K = min(10, N) would weight all 10; at N = 20 both are the paper's K = 10."""
    state, thetas, returns = _batch(7, n=n)
    strategy = get_strategy("ephe-cw-mirrored")
    options = strategy.parse_options({}, n, 4)
    assert options.k == k
    _, info = strategy.tell(state, thetas, returns, options)
    assert info.discarded == n - k
    worst_first = np.argsort(returns)
    assert np.all(info.weights[worst_first[: n - k]] == 0)
    assert np.all(info.weights[worst_first[n - k :]] > 0)
    # the weights are ln(K + ½) − ln rank over the K best (Eq. 5's CW weights), normalized
    expected = np.log(k + 0.5) - np.log(np.arange(1, k + 1))
    best_first = worst_first[::-1][:k]
    np.testing.assert_allclose(info.weights[best_first], expected / expected.sum(), rtol=1e-12)
