"""The reuse methods' pool, guards, notes and memory (server/strategies/reuse.py) on batches
small enough to work out by hand: which stored entries enter the pool and in what order, the
√M truncation over the entries actually pooled, the baseline lowered to keep ``min_kept``,
σ's floor relative to σ₀, late results used once, and each note word for word."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy.stats import norm

from server.strategies import SearchState, get_strategy
from server.strategies.reuse import MAX_HISTORY, importance_weights, log_density, with_late
from server.strategies.trust import effective_number, temper

#: the guards off
OFF = {"min_kept": 1.0, "sigma_floor_ratio": 0.0}


def _entry(eta: list[float], sigma: list[float], thetas: Any, returns: list[float]) -> Any:
    return {"eta": eta, "sigma": sigma, "thetas": thetas, "returns": returns}


def test_log_density_is_the_gaussians_up_to_its_constant() -> None:
    thetas = np.array([[0.5, -1.0], [2.0, 0.25], [0.0, 0.0]])
    eta, sigma = np.array([0.3, -0.2]), np.array([1.5, 0.4])
    exact = norm.logpdf(thetas, eta, sigma).sum(axis=1)
    np.testing.assert_allclose(log_density(thetas, eta, sigma), exact + math.log(2 * math.pi))


def test_no_entry_is_pooled_while_sigma_has_collapsed() -> None:
    entry = _entry([0.0, 0.0], [1.0, 1.0], [[0.1, 0.2]], [7.0])
    state = SearchState([0.0, 0.0], [1.0, 0.0], {"history": [entry], "late": [entry]})
    current = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    pool, returns, v, ess = importance_weights(state, current, np.array([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(pool, current)
    np.testing.assert_array_equal(returns, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(v, [1.0, 1.0, 1.0])
    assert ess == 3.0


def test_a_collapsed_entry_is_skipped_and_the_others_truncated_at_root_m_of_the_rest() -> None:
    collapsed = _entry([0.0], [0.0], [[0.0], [0.0]], [4.0, 4.0])
    far = _entry([10.0], [0.1], [[0.0]], [5.0])  # raw ratio e^5000
    late = _entry([0.0], [1.0], [[0.5]], [6.0])  # the current distribution: ratio 1
    state = SearchState([0.0], [1.0], {"history": [collapsed, far], "late": [late]})
    pool, returns, v, ess = importance_weights(state, np.array([[0.1], [-0.1]]), np.ones(2))
    # pooled: the batch, then the history, then the late results; M = 4, so the far sample
    # weighs √4 = 2 (it would be √6 if the collapsed entry's two rows were counted)
    np.testing.assert_array_equal(pool[:, 0], [0.1, -0.1, 0.0, 0.5])
    np.testing.assert_array_equal(returns, [1.0, 1.0, 5.0, 6.0])
    r = np.array([1.0, 1.0, 2.0, 1.0])
    np.testing.assert_allclose(v, 2 * r / r.sum(), rtol=1e-12)
    assert ess == pytest.approx(float(v.sum() ** 2 / np.sum(v**2)), rel=1e-12)


def test_history_is_bounded_by_name() -> None:
    strategy = get_strategy("ephe-iw-ab-mean")
    assert strategy.parse_options({"history": MAX_HISTORY}, 10, 2).history == MAX_HISTORY
    with pytest.raises(ValueError) as refused:
        strategy.parse_options({"history": MAX_HISTORY + 1}, 10, 2)
    assert str(refused.value) == "option 'history' must be an integer in 0..50, got 51"


@pytest.mark.parametrize(("n", "keep"), [(2, 2), (3, 2), (5, 2), (10, 5), (21, 10)])
def test_fixed_keeps_half_the_batch_by_default(n: int, keep: int) -> None:
    strategy = get_strategy("ephe-iw-fixed")
    assert strategy.parse_options({}, n, 2).keep == keep
    assert strategy.parse_options({"keep": None}, n, 2).keep == keep
    assert strategy.parse_options({"keep": 2}, n, 2).keep == 2


def _tell(name: str, raw: dict[str, Any], state: SearchState, thetas: Any, returns: Any) -> Any:
    strategy = get_strategy(name)
    n, dim = np.shape(thetas)
    options = strategy.parse_options(raw, n, dim)
    return strategy.tell(state, np.asarray(thetas, float), np.asarray(returns, float), options)


#: N = 10, one θ per sample; three good returns and seven of 1
THETAS = np.arange(10.0).reshape(10, 1)
RETURNS = np.array([10.0, 9.5, 9.0] + [1.0] * 7)


def test_the_baseline_is_lowered_until_min_kept_samples_are_above_it() -> None:
    """mean R = 3.55, but min_kept 2.5 lowers b to the return with ≥ 2.5 of mass above: 1."""
    raw = {"history": 0, "min_kept": 2.5, "sigma_floor_ratio": 0.0}
    new, info = _tell("ephe-iw-ab-mean", raw, SearchState([4.0], [3.0]), THETAS, RETURNS)
    assert info.baseline == pytest.approx(1.0, rel=1e-15)
    w = np.array([9.0, 8.5, 8.0])
    assert effective_number(w) >= 2.5  # not tempered
    np.testing.assert_allclose(info.weights, np.r_[w / w.sum(), np.zeros(7)], rtol=1e-14)
    assert info.discarded == 7
    eta = float(w @ [0.0, 1.0, 2.0]) / w.sum()
    assert new.eta[0] == pytest.approx(eta, rel=1e-14)
    assert info.note == "reused 0 samples, importance ESS 10.0"
    # without min_kept the mean is the baseline
    plain_state = SearchState([4.0], [3.0])
    _, plain = _tell("ephe-iw-ab-mean", {"history": 0, **OFF}, plain_state, THETAS, RETURNS)
    assert plain.baseline == pytest.approx(3.55, rel=1e-14)


def test_the_baseline_is_in_return_units_whatever_their_scale() -> None:
    raw = {"history": 0, **OFF}
    for factor in (1e-3, 1.0, 1e6):
        _, info = _tell("ephe-iw-ab-mean", raw, SearchState([0.0], [1.0]), THETAS, factor * RETURNS)
        assert info.baseline == pytest.approx(3.55 * factor, rel=1e-14)
        _, fixed = _tell("ephe-iw-fixed", raw, SearchState([0.0], [1.0]), THETAS, factor * RETURNS)
        assert fixed.baseline == pytest.approx(1.0 * factor, rel=1e-14)  # keep 5: the 5th best


def test_tempering_is_noted_with_its_tau() -> None:
    returns = np.array([100.0] + [1.0 + 0.1 * i for i in range(9)])
    raw = {"history": 0, "min_kept": 3.0, "sigma_floor_ratio": 0.0}
    _, info = _tell("ephe-iw-ab-mean", raw, SearchState([4.0], [3.0]), THETAS, returns)
    # b = min(mean, the return with 3 above) = 1.6; w = R − b over the four best, tempered
    scaled = returns / 100.0
    w = np.maximum(0.0, scaled - scaled[np.argsort(-scaled)[3]])
    p, tau = temper(w, 3.0)
    assert 0.0 < tau < 1.0
    np.testing.assert_allclose(info.weights, p, rtol=1e-12)
    assert info.note == (
        f"reused 0 samples, importance ESS 10.0; weights tempered (τ = {tau:.3g}) to keep 3"
    )


def test_no_weight_keeps_the_distribution_and_says_so() -> None:
    state = SearchState([1.0, 2.0], [0.5, 0.25])
    thetas = [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]
    new, info = _tell("ephe-iw-ab-mean", {"history": 0}, state, thetas, [2.0] * 4)
    np.testing.assert_array_equal(new.eta, [1.0, 2.0])
    np.testing.assert_array_equal(new.sigma, [0.5, 0.25])
    np.testing.assert_array_equal(info.weights, np.zeros(4))
    assert info.discarded == 4
    assert (
        info.note == "reused 0 samples, importance ESS 4.0; no sample has weight; distribution kept"
    )


def test_the_kl_bound_is_noted_with_its_alpha() -> None:
    raw = {"history": 0, **OFF, "kl_bound": 0.01}
    new, info = _tell("ephe-iw-ab-mean", raw, SearchState([0.0], [1.0]), THETAS, RETURNS)
    alpha = float(info.note.split("α = ")[1].split(" ")[0])
    assert 0.0 < alpha < 1.0
    assert info.note.endswith(f"; step shortened to α = {alpha:.3g} by the KL bound")
    # the full step would go to the weighted fit; the bounded one stops on its line
    w = np.array([6.45, 5.95, 5.45])
    eta_fit = float(w @ [0.0, 1.0, 2.0]) / w.sum()
    assert 0.0 < new.eta[0] < eta_fit


def test_sigma_is_floored_at_its_ratio_of_sigma0_or_the_absolute_floor() -> None:
    """The two best samples share one θ: the fit's σ is 0, so σ' is the floor itself."""
    thetas = [[1.0, 1.0], [1.0, 1.0], [5.0, -5.0], [6.0, 6.0]]
    returns = [3.0, 3.0, 1.0, 1.0]
    state = SearchState([0.0, 0.0], [1.0, 1.0], {"history": [], "sigma0": [2.0, 0.01]})
    raw = {"history": 0, "min_kept": 1.0, "sigma_floor_ratio": 0.5, "sigma_floor": 0.1}
    new, _ = _tell("ephe-iw-ab-mean", raw, state, thetas, returns)
    np.testing.assert_array_equal(new.eta, [1.0, 1.0])
    # max(0.1, 0.5 · σ₀) per parameter, σ₀ from the memory, not the current σ
    np.testing.assert_allclose(new.sigma, [1.0, 0.1], rtol=1e-15)
    assert new.memory["sigma0"] == [2.0, 0.01]
    # a first update takes σ₀ from its state and keeps it
    first, _ = _tell("ephe-iw-ab-mean", raw, SearchState([0.0, 0.0], [0.4, 3.0]), thetas, returns)
    np.testing.assert_allclose(first.sigma, [0.2, 1.5], rtol=1e-15)
    assert first.memory["sigma0"] == [0.4, 3.0]


def test_late_results_are_pooled_once_counted_and_dropped() -> None:
    late = [
        _entry([0.0], [1.0], [[0.5], [1.5]], [2.0, 3.0]),
        _entry([0.0], [0.0], [[9.0]], [9.0]),  # a collapsed origin: not pooled, not counted
    ]
    state = with_late(SearchState([0.0], [1.0], {"history": [], "keep": "me"}), late)
    assert state.memory["late"] == late and state.memory["keep"] == "me"
    new, info = _tell("ephe-iw-ab-mean", {"history": 1, **OFF}, state, [[0.0], [1.0]], [1.0, 4.0])
    assert (info.note or "").startswith("reused 2 samples (2 of them late results), importance")
    assert "late" not in new.memory and new.memory["keep"] == "me"
    # the batch alone is remembered, with the distribution it was drawn from
    assert new.memory["history"] == [_entry([0.0], [1.0], [[0.0], [1.0]], [1.0, 4.0])]
    last = new.memory["last_update"]
    assert last["pooled"] == 4 and last["late"] == 2
    assert last["importance_ess"] == pytest.approx(4.0, rel=1e-12)  # one distribution: v = 1


def test_late_results_of_a_collapsed_state_are_not_counted() -> None:
    late = [_entry([0.0], [1.0], [[0.5]], [2.0])]
    state = with_late(SearchState([0.0, 0.0], [1.0, 0.0]), [{**late[0], "sigma": [1.0, 1.0]}])
    thetas = [[0.0, 0.0], [1.0, 0.0]]
    new, info = _tell("ephe-iw-ab-mean", {"history": 1, **OFF}, state, thetas, [1.0, 4.0])
    assert (info.note or "").startswith("reused 0 samples, importance ESS 2.0")
    assert new.memory["last_update"] == {"importance_ess": 2.0, "pooled": 2, "late": 0}


@pytest.mark.parametrize("history", [0, 1, 3])
def test_the_memory_keeps_the_last_h_batches(history: int) -> None:
    strategy = get_strategy("ephe-iw-cw")
    options = strategy.parse_options({"history": history}, 4, 1)
    state = strategy.init(np.zeros(1), np.ones(1), options, np.random.default_rng(0))
    batches = []
    for it in range(4):
        thetas = np.array([[it], [it + 0.5], [it - 0.5], [it + 0.25]], dtype=float)
        batches.append(thetas[:, 0].tolist())
        state, _ = strategy.tell(state, thetas, np.array([4.0, 3.0, 2.0, 1.0]), options)
    kept = [[row[0] for row in e["thetas"]] for e in state.memory["history"]]
    assert kept == (batches[-history:] if history else [])
    assert state.memory["sigma0"] == [1.0]


def test_rw_notes_its_temperature_or_that_none_is_determined() -> None:
    raw = {"history": 0, **OFF}
    _, info = _tell("ephe-iw-rw", raw, SearchState([0.0], [1.0]), THETAS, RETURNS)
    t = float((info.note or "").split("η_T = ")[1].split(";")[0])
    assert t > 0
    assert info.note == f"reused 0 samples, importance ESS 10.0; REPS temperature η_T = {t:.6g}"
    assert info.baseline is None
    _, same = _tell("ephe-iw-rw", raw, SearchState([0.0], [1.0]), THETAS, np.ones(10))
    assert same.note == "reused 0 samples, importance ESS 10.0; REPS temperature η_T = undetermined"
    np.testing.assert_allclose(same.weights, np.full(10, 0.1), rtol=1e-15)


def test_an_explicit_keep_sets_the_fixed_baseline() -> None:
    raw = {"history": 0, **OFF}
    for keep, expected in ((2, 9.5), (3, 9.0), (4, 1.0)):
        state = SearchState([0.0], [1.0])
        _, info = _tell("ephe-iw-fixed", {**raw, "keep": keep}, state, THETAS, RETURNS)
        assert info.baseline == pytest.approx(expected, rel=1e-14)


def test_stale_samples_weigh_by_their_density_ratio_in_the_fit() -> None:
    """One earlier batch drawn from N(1, 2²): its samples' v ∝ N(θ|0, 1)/N(θ|1, 2²), and
    EPHE-AB-mean's weights are v·max(0, R − Σ v R / Σ v), worked out with scipy's densities."""
    old_thetas, old_returns = [[-0.5], [2.0], [0.3]], [3.0, 0.5, 2.5]
    entry = _entry([1.0], [2.0], old_thetas, old_returns)
    state = SearchState([0.0], [1.0], {"history": [entry], "sigma0": [1.0]})
    thetas, returns = np.array([[0.2], [-1.0], [1.1]]), np.array([1.0, 4.0, 0.2])
    new, info = _tell("ephe-iw-ab-mean", {"history": 1, **OFF}, state, thetas, returns)
    old = np.array(old_thetas)[:, 0]
    ratio = norm.pdf(old, 0.0, 1.0) / norm.pdf(old, 1.0, 2.0)
    assert np.all(ratio < math.sqrt(6))  # none truncated
    r = np.r_[np.ones(3), ratio]
    v = 3 * r / r.sum()
    pool_r = np.r_[returns, old_returns]
    baseline = float(v @ pool_r / v.sum())
    assert info.baseline == pytest.approx(baseline, rel=1e-12)
    w = v * np.maximum(0.0, pool_r - baseline)
    p = w / w.sum()
    pool_t = np.r_[thetas[:, 0], old]
    eta = float(p @ pool_t)
    np.testing.assert_allclose(info.weights, p[:3], rtol=1e-12)
    assert new.eta[0] == pytest.approx(eta, rel=1e-12)
    assert new.sigma[0] == pytest.approx(math.sqrt(float(p @ (pool_t - eta) ** 2)), rel=1e-12)
    ess = float(v.sum() ** 2 / np.sum(v**2))
    assert info.note == f"reused 3 samples, importance ESS {ess:.1f}"
    assert new.memory["last_update"]["importance_ess"] == pytest.approx(ess, rel=1e-12)


def test_the_memory_holds_the_history_sigma0_and_the_last_update_only() -> None:
    strategy = get_strategy("ephe-iw-k")
    options = strategy.parse_options({}, 4, 1)
    state = strategy.init(np.zeros(1), np.ones(1), options, np.random.default_rng(0))
    assert state.memory == {"history": []}
    new, _ = strategy.tell(state, np.array([[0.0], [1.0], [2.0], [3.0]]), np.ones(4), options)
    assert sorted(new.memory) == ["history", "last_update", "sigma0"]


def test_a_kl_bound_the_step_stays_within_is_not_noted() -> None:
    raw = {"history": 0, **OFF, "kl_bound": 100.0}
    new, info = _tell("ephe-iw-ab-mean", raw, SearchState([0.0], [1.0]), THETAS, RETURNS)
    plain = SearchState([0.0], [1.0])
    _, free = _tell("ephe-iw-ab-mean", {"history": 0, **OFF}, plain, THETAS, RETURNS)
    assert info.note == free.note == "reused 0 samples, importance ESS 10.0"
    assert new.eta[0] == pytest.approx(float(np.array([6.45, 5.95, 5.45]) @ [0, 1, 2]) / 17.85)


def test_a_non_positive_return_is_refused_by_the_methods_name() -> None:
    with pytest.raises(ValueError) as refused:
        _tell("ephe-iw-k", {}, SearchState([0.0], [1.0]), THETAS, RETURNS - 1.0)
    assert str(refused.value).startswith("method 'ephe-iw-k' needs every return > 0")


def test_returns_near_the_float_range_weigh_as_their_scaled_copy() -> None:
    # Σ v R of 1e307 · RETURNS is 3.55e308, beyond the float range: weighing R / max|R| is
    # what keeps the update finite and the same as at unit scale
    raw = {"history": 0, **OFF}
    new, info = _tell("ephe-iw-ab-mean", raw, SearchState([0.0], [1.0]), THETAS, 1e307 * RETURNS)
    unit, unit_info = _tell("ephe-iw-ab-mean", raw, SearchState([0.0], [1.0]), THETAS, RETURNS)
    np.testing.assert_allclose(info.weights, unit_info.weights, rtol=1e-14)
    np.testing.assert_allclose(new.eta, unit.eta, rtol=1e-14)
    assert info.baseline == pytest.approx(3.55e307, rel=1e-14)
