"""What every method promises the learner service (``server.strategies.base.Strategy``)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from server.strategies import METHODS, SearchState, get_strategy
from server.strategies.base import Array

EM_METHODS = ("ephe", "ephe-k", "ephe-fixed", "ephe-ab-mean", "ephe-ab-sd", "ephe-cw", "ephe-rw")
GRADIENT_METHODS = ("pgpe", "nes", "sys-pgpe", "snes")
#: methods whose update does not depend on the order of the samples in the batch (sys-pgpe's
#: samples are pairs, FEM's stream is ordered, CMA-ES's ties are ranked by position)
REUSE_METHODS = (
    "ephe-iw-ab-mean",
    "ephe-iw-k",
    "ephe-iw-fixed",
    "ephe-iw-cw",
    "ephe-iw-rw",
    "ephe-cw-mirrored",
)
ORDER_FREE = (*EM_METHODS, "pgpe", "nes", "snes", *REUSE_METHODS)
BASELINE_METHODS = ("ephe-fixed", "ephe-ab-mean", "ephe-ab-sd")
POSITIVE_ONLY = ("ephe", "ephe-k", "ephe-iw-k")


def minimum_n(name: str) -> int:
    return 3 if name == "cma-es" else 2


def make(
    name: str, n: int = 20, dim: int = 3, raw: dict[str, Any] | None = None, sigma0: float = 1.0
) -> tuple[Any, Any, SearchState]:
    strategy = get_strategy(name)
    options = strategy.parse_options(raw or {}, n, dim)
    state = strategy.init(
        np.linspace(-1.0, 1.0, dim), np.full(dim, sigma0), options, np.random.default_rng(0)
    )
    return strategy, options, state


def positive_returns(thetas: Array) -> Array:
    """A concave objective made positive: every method's returns can be this."""
    return np.exp(-np.sum((thetas - 0.5) ** 2, axis=1) / 4.0)


def test_methods_are_listed_in_the_documented_order() -> None:
    documented = (
        "ephe",
        "ephe-k",
        "ephe-fixed",
        "ephe-ab-mean",
        "ephe-ab-sd",
        "ephe-cw",
        "ephe-rw",
        "pgpe",
        "nes",
        "sys-pgpe",
        "snes",
        "fem",
        "cma-es",
        *REUSE_METHODS,
    )
    assert documented == METHODS


@pytest.mark.parametrize("name", METHODS)
def test_get_strategy_returns_the_named_method(name: str) -> None:
    strategy = get_strategy(name)
    assert strategy.name == name
    assert strategy.requires_positive_returns == (name in POSITIVE_ONLY)


def test_unknown_method_names_the_known_ones() -> None:
    with pytest.raises(KeyError) as excinfo:
        get_strategy("ephe-ab-median")
    message = str(excinfo.value)
    assert "ephe-ab-median" in message
    assert all(name in message for name in METHODS)


@pytest.mark.parametrize("name", METHODS)
def test_ask_is_deterministic_given_the_generator(name: str) -> None:
    strategy, options, state = make(name)
    first = strategy.ask(state, np.random.default_rng(42), 20, options)
    second = strategy.ask(state, np.random.default_rng(42), 20, options)
    other = strategy.ask(state, np.random.default_rng(43), 20, options)
    assert first.shape == (20, 3)
    assert first.dtype == np.float64
    np.testing.assert_array_equal(first, second)
    assert not np.array_equal(first, other)


@pytest.mark.parametrize("name", METHODS)
def test_ask_samples_the_search_distribution(name: str) -> None:
    """θ ~ N(η, σ²) per parameter (Eq. 3's sampling), before and after an update."""
    strategy, options, state = make(name, sigma0=1.5)
    thetas = strategy.ask(state, np.random.default_rng(1), 20, options)
    updated, _ = strategy.tell(state, thetas, positive_returns(thetas), options)
    for current in (state, updated):
        assert np.all(current.sigma > 0)
        n = 40_000
        draws = strategy.ask(current, np.random.default_rng(2), n, options)
        assert draws.shape == (n, 3)
        # 6 standard errors: a false alarm has probability ~1e-8 per coordinate
        mean_error = np.abs(draws.mean(axis=0) - current.eta) / (current.sigma / np.sqrt(n))
        assert np.all(mean_error < 6.0)
        sd_error = np.abs(draws.std(axis=0, ddof=1) - current.sigma) / (
            current.sigma / np.sqrt(2 * n)
        )
        assert np.all(sd_error < 6.0)


@pytest.mark.parametrize("name", METHODS)
def test_state_json_round_trip_gives_bit_identical_updates(name: str) -> None:
    strategy, options, state = make(name)
    rng = np.random.default_rng(3)
    for _ in range(2):  # the second round carries memory (FEM's window, REPS, pycma)
        thetas = strategy.ask(state, rng, 20, options)
        returns = positive_returns(thetas)
        wire = json.loads(json.dumps(state.to_json()))
        restored = SearchState.from_json(wire)
        assert restored == state
        stored_options = strategy.parse_options(json.loads(json.dumps(options.to_json())), 20, 3)
        direct, direct_info = strategy.tell(state, thetas, returns, options)
        again, again_info = strategy.tell(restored, thetas, returns, stored_options)
        assert direct == again
        np.testing.assert_array_equal(direct_info.weights, again_info.weights)
        assert direct_info.to_json() == again_info.to_json()
        state = direct


@pytest.mark.parametrize("name", METHODS)
def test_tell_never_mutates_its_inputs(name: str) -> None:
    strategy, options, state = make(name)
    thetas = strategy.ask(state, np.random.default_rng(4), 20, options)
    returns = positive_returns(thetas)
    kept = (thetas.copy(), returns.copy(), state.to_json(), json.dumps(options.to_json()))
    new_state, info = strategy.tell(state, thetas, returns, options)
    np.testing.assert_array_equal(thetas, kept[0])
    np.testing.assert_array_equal(returns, kept[1])
    assert state.to_json() == kept[2]
    assert json.dumps(options.to_json()) == kept[3]
    assert new_state is not state
    with pytest.raises(ValueError):
        new_state.eta[0] = 1.0  # states are frozen all the way down
    with pytest.raises(ValueError):
        info.weights[0] = 1.0


@pytest.mark.parametrize("name", METHODS)
def test_sigma_never_falls_below_sigma_floor(name: str) -> None:
    floor = 0.3
    raw: dict[str, Any] = {"sigma_floor": floor}
    if name in GRADIENT_METHODS:
        raw["alpha_sigma"] = 0.5  # fast enough to reach the floor in a few steps
    strategy, options, state = make(name, raw=raw, sigma0=1.0)
    assert options.sigma_floor == floor
    rng = np.random.default_rng(5)
    reached = False
    for _ in range(15):
        thetas = strategy.ask(state, rng, 20, options)
        # the best θ is the current mean: every method shrinks σ, far below the floor without it
        returns = np.exp(-np.sum((thetas - state.eta) ** 2, axis=1))
        state, _ = strategy.tell(state, thetas, returns, options)
        assert np.all(state.sigma >= floor)
        reached = reached or bool(np.any(state.sigma <= floor * (1 + 1e-9)))
    assert reached  # the floor did bind, so the test could have failed


@pytest.mark.parametrize("name", METHODS)
def test_all_equal_returns_give_a_finite_state(name: str) -> None:
    strategy, options, state = make(name)
    thetas = strategy.ask(state, np.random.default_rng(6), 20, options)
    new_state, info = strategy.tell(state, thetas, np.full(20, 0.1), options)
    assert np.all(np.isfinite(new_state.eta))
    assert np.all(np.isfinite(new_state.sigma))
    assert np.all(np.isfinite(info.weights))
    if name in BASELINE_METHODS or name in GRADIENT_METHODS:
        # nothing exceeds a baseline that every return equals; a gradient of zero moves nothing
        np.testing.assert_array_equal(new_state.eta, state.eta)
        np.testing.assert_array_equal(new_state.sigma, state.sigma)
        assert info.note is not None
    if name in ("ephe", "ephe-k", "ephe-cw", "ephe-rw"):
        # ties share their ranks: every sample weighs the same, the batch is refitted
        np.testing.assert_allclose(info.weights, np.full(20, 1 / 20), rtol=1e-12)
        np.testing.assert_allclose(new_state.eta, thetas.mean(axis=0), rtol=1e-12)
        np.testing.assert_allclose(new_state.sigma, thetas.std(axis=0), rtol=1e-12)


UPHILL_OPTIONS: dict[str, dict[str, Any]] = {
    "pgpe": {"alpha_eta": 0.02, "alpha_sigma": 0.002},
    "nes": {"alpha_eta": 0.02, "alpha_sigma": 0.01},
    "fem": {"forgetting": 0.3},
}


@pytest.mark.parametrize("name", METHODS)
def test_uphill_on_a_concave_quadratic(name: str) -> None:
    """f(θ) = −‖θ − θ*‖², passed as exp(f/4) > 0 to the methods that need R > 0."""
    target = np.array([2.0, -1.0, 0.5])
    strategy = get_strategy(name)
    options = strategy.parse_options(UPHILL_OPTIONS.get(name, {}), 20, 3)
    # the paper starts PGPE/NES narrow and the EM methods wide ("EPHE uses large initial
    # variance to explore"); the EM rule shrinks σ fast, so it must start wide enough to travel
    sigma0 = 0.5 if name in GRADIENT_METHODS else 2.0
    state = strategy.init(np.zeros(3), np.full(3, sigma0), options, np.random.default_rng(0))
    rng = np.random.default_rng(7)
    start = float(np.linalg.norm(state.eta - target))
    for _ in range(40):
        thetas = strategy.ask(state, rng, 20, options)
        f = -np.sum((thetas - target) ** 2, axis=1)
        returns = np.exp(f / 4.0) if strategy.requires_positive_returns else f
        state, _ = strategy.tell(state, thetas, returns, options)
    assert float(np.linalg.norm(state.eta - target)) < 0.5 * start


@pytest.mark.parametrize("name", ORDER_FREE)
def test_update_does_not_depend_on_sample_order(name: str) -> None:
    strategy, options, state = make(name)
    rng = np.random.default_rng(8)
    thetas = strategy.ask(state, rng, 20, options)
    returns = np.round(positive_returns(thetas), 2)  # rounding makes ties, the hard case
    permutation = rng.permutation(20)
    straight, info = strategy.tell(state, thetas, returns, options)
    shuffled, shuffled_info = strategy.tell(
        state, thetas[permutation], returns[permutation], options
    )
    np.testing.assert_allclose(shuffled.eta, straight.eta, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(shuffled.sigma, straight.sigma, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(shuffled_info.weights, info.weights[permutation], atol=1e-12)


@pytest.mark.parametrize("name", POSITIVE_ONLY)
def test_methods_that_need_positive_returns_refuse_others(name: str) -> None:
    strategy, options, state = make(name)
    thetas = strategy.ask(state, np.random.default_rng(9), 20, options)
    returns = positive_returns(thetas)
    returns[3] = 0.0
    with pytest.raises(ValueError, match="needs every return > 0"):
        strategy.tell(state, thetas, returns, options)


@pytest.mark.parametrize("name", [m for m in METHODS if m not in POSITIVE_ONLY])
def test_other_methods_take_returns_of_any_sign(name: str) -> None:
    strategy, options, state = make(name)
    thetas = strategy.ask(state, np.random.default_rng(10), 20, options)
    returns = positive_returns(thetas) - 0.7  # mixed signs
    assert returns.min() < 0 < returns.max()
    new_state, _ = strategy.tell(state, thetas, returns, options)
    assert np.all(np.isfinite(new_state.eta)) and np.all(np.isfinite(new_state.sigma))


@pytest.mark.parametrize("name", METHODS)
def test_non_finite_or_misshapen_batches_are_refused(name: str) -> None:
    strategy, options, state = make(name)
    thetas = strategy.ask(state, np.random.default_rng(11), 20, options)
    returns = positive_returns(thetas)
    bad_returns = returns.copy()
    bad_returns[0] = np.nan
    bad_thetas = thetas.copy()
    bad_thetas[1, 2] = np.inf
    with pytest.raises(ValueError, match="finite"):
        strategy.tell(state, thetas, bad_returns, options)
    with pytest.raises(ValueError, match="finite"):
        strategy.tell(state, bad_thetas, returns, options)
    with pytest.raises(ValueError, match="shape"):
        strategy.tell(state, thetas[:, :2], returns, options)
    with pytest.raises(ValueError, match="shape"):
        strategy.tell(state, thetas, returns[:-1], options)


@pytest.mark.parametrize("name", METHODS)
def test_init_refuses_sigma0_below_the_floor(name: str) -> None:
    strategy = get_strategy(name)
    options = strategy.parse_options({"sigma_floor": 0.5}, 20, 2)
    with pytest.raises(ValueError, match="sigma0"):
        strategy.init(np.zeros(2), np.array([1.0, 0.4]), options, np.random.default_rng(0))
    with pytest.raises(ValueError, match="same length"):
        strategy.init(np.zeros(2), np.ones(3), options, np.random.default_rng(0))


@pytest.mark.parametrize("name", METHODS)
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_shapes_over_sizes(name: str, data: st.DataObject) -> None:
    """Any L in 1..8 and N in 2..30: shapes, finiteness, the floor and the discard count."""
    dim = data.draw(st.integers(1, 8), label="L")
    n = data.draw(st.integers(minimum_n(name), 30), label="N")
    seed = data.draw(st.integers(0, 2**32 - 1), label="seed")
    strategy = get_strategy(name)
    options = strategy.parse_options({}, n, dim)
    rng = np.random.default_rng(seed)
    state = strategy.init(rng.normal(size=dim), rng.uniform(0.1, 3.0, dim), options, rng)
    for _ in range(2):
        thetas = strategy.ask(state, rng, n, options)
        assert thetas.shape == (n, dim)
        returns = rng.uniform(0.1, 10.0, n)
        state, info = strategy.tell(state, thetas, returns, options)
        assert state.eta.shape == (dim,) and state.sigma.shape == (dim,)
        assert np.all(np.isfinite(state.eta)) and np.all(np.isfinite(state.sigma))
        assert np.all(state.sigma >= options.sigma_floor)
        assert info.weights.shape == (n,)
        assert 0 <= info.discarded <= n
        if name in EM_METHODS:
            assert info.discarded == int(np.count_nonzero(info.weights == 0))
            assert info.discarded == n or abs(float(info.weights.sum()) - 1.0) < 1e-12
