"""CMA-ES through cmaes: the library's own loop bit for bit, a small constant state of arrays."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path
from typing import Any

import cmaes
import httpx
import numpy as np
import pytest
from cma.recombination_weights import RecombinationWeights

from bench.cma_cost import Normal
from server.settings import Settings
from server.strategies import SearchState, get_strategy, packed
from server.strategies.base import Array
from tests.servers import experiment_body

OLD_STATE = Path(__file__).parent / "data" / "pycma_state_v4.6.json"


def objective(thetas: Array) -> Array:
    """A concave quadratic with its optimum at (1, −2, 0.5, 1, −2, ...)."""
    optimum = np.resize([1.0, -2.0, 0.5], thetas.shape[1])
    return -np.sum((thetas - optimum) ** 2, axis=1)


def make(n: int = 20, dim: int = 3, raw: dict[str, Any] | None = None) -> tuple[Any, Any, Any]:
    strategy = get_strategy("cma-es")
    options = strategy.parse_options(raw or {}, n, dim)
    state = strategy.init(np.zeros(dim), np.ones(dim), options, np.random.default_rng(0))
    return strategy, options, state


@pytest.mark.parametrize(("dim", "n"), [(3, 20), (1, 5), (3, 4), (12, 8), (60, 12)])
def test_matches_the_librarys_own_ask_tell_loop_bit_for_bit(dim: int, n: int) -> None:
    strategy = get_strategy("cma-es")
    options = strategy.parse_options({}, n, dim)
    eta0, sigma0 = np.linspace(-1, 1, dim), np.linspace(0.5, 2.0, dim)
    state = strategy.init(eta0, sigma0, options, np.random.default_rng(0))
    reference = cmaes.CMA(mean=eta0, sigma=1.0, population_size=n, cov=np.diag(sigma0**2))
    np.testing.assert_array_equal(state.eta, eta0)
    np.testing.assert_array_equal(state.sigma, sigma0)
    for iteration in range(15):
        thetas = strategy.ask(state, np.random.default_rng(iteration), n, options)
        reference._rng = Normal(np.random.default_rng(iteration))
        expected = np.array([reference.ask() for _ in range(n)])
        np.testing.assert_array_equal(thetas, expected)
        state, info = strategy.tell(state, thetas, objective(thetas), options)
        told = zip(expected, objective(expected), strict=True)
        reference.tell([(x, -float(r)) for x, r in told])
        np.testing.assert_array_equal(state.eta, reference.mean)
        assert state.memory["step_size"] == reference._sigma
        assert state.memory["generation"] == reference.generation == iteration + 1
        np.testing.assert_array_equal(state.memory["p_sigma"], reference._p_sigma)
        np.testing.assert_array_equal(state.memory["p_c"], reference._pc)
        b, d = reference._eigen_decomposition()  # what the library's next ask does first
        np.testing.assert_array_equal(state.memory["eigenvalues_sqrt"], d)
        np.testing.assert_array_equal(state.sigma, reference._sigma * np.sqrt((b**2) @ d**2))
        np.testing.assert_allclose(state.sigma**2, reference._sigma**2 * np.diag(reference._C))
        assert info.discarded == n - n // 2


def test_the_state_is_plain_json_of_constant_size() -> None:
    strategy, options, state = make(n=20, dim=7)
    sizes = []
    for i in range(60):
        thetas = strategy.ask(state, np.random.default_rng(i), 20, options)
        state, _ = strategy.tell(state, thetas, objective(thetas), options)
        sizes.append(len(json.dumps(state.to_json())))
    assert max(sizes) - min(sizes) < 200  # digits of the floats, never a history
    memory = state.memory
    assert set(memory) == {
        "format",
        "generation",
        "step_size",
        "p_sigma",
        "p_c",
        "eigenvectors",
        "eigenvalues_sqrt",
    }
    assert memory["eigenvectors"]["shape"] == [7, 7] and memory["generation"] == 60


def test_initial_distribution_is_eta0_and_sigma0() -> None:
    strategy = get_strategy("cma-es")
    options = strategy.parse_options({}, 20, 3)
    state = strategy.init(
        np.array([0.0, 5.0, -2.0]), np.array([35.0, 5.0, 1.0]), options, np.random.default_rng(0)
    )
    np.testing.assert_array_equal(state.eta, [0.0, 5.0, -2.0])
    np.testing.assert_array_equal(state.sigma, [35.0, 5.0, 1.0])


def test_weights_are_the_recombination_weights_by_rank() -> None:
    strategy, options, state = make()
    thetas = strategy.ask(state, np.random.default_rng(1), 20, options)
    returns = objective(thetas)
    new_state, info = strategy.tell(state, thetas, returns, options)
    order = np.argsort(-returns)
    positive = RecombinationWeights(20).positive_weights  # pycma's numbers, the same formula
    np.testing.assert_allclose(info.weights[order][:10], positive, rtol=1e-14)
    assert np.all(info.weights[order][10:] == 0)
    assert info.discarded == 10 and info.baseline is None
    # the mean update, closed form: m' = m + Σ w_k (x_(k) − m) with the positive weights
    expected = state.eta + positive @ (thetas[order][:10] - state.eta)
    np.testing.assert_allclose(new_state.eta, expected, rtol=1e-12, atol=1e-15)


def test_rows_clipped_to_bounds_after_asking_are_accepted() -> None:
    strategy, options, state = make()
    state = strategy.init(np.zeros(3), np.full(3, 2.0), options, np.random.default_rng(0))
    thetas = np.clip(strategy.ask(state, np.random.default_rng(2), 20, options), -0.5, 0.5)
    assert np.any(np.abs(thetas) == 0.5)
    new_state, _ = strategy.tell(state, thetas, objective(thetas), options)
    # the new mean is a weighted mean of the told rows, so it stays inside the bounds
    assert np.all(np.abs(new_state.eta) <= 0.5)
    assert np.all(np.isfinite(new_state.sigma))


def test_numpys_global_generator_is_never_touched() -> None:
    np.random.seed(12345)  # noqa: NPY002
    before = np.random.get_state()  # noqa: NPY002
    strategy, options, state = make()
    for i in range(3):
        thetas = strategy.ask(state, np.random.default_rng(i), 20, options)
        state, _ = strategy.tell(state, thetas, objective(thetas), options)
    after = np.random.get_state()  # noqa: NPY002
    assert before[0] == after[0]
    np.testing.assert_array_equal(before[1], after[1])
    assert before[2:] == after[2:]


def test_sigma_floor_holds_every_marginal_sd() -> None:
    strategy, options, state = make(raw={"sigma_floor": 0.3})
    for i in range(30):
        thetas = strategy.ask(state, np.random.default_rng(i), 20, options)
        state, _ = strategy.tell(state, thetas, objective(thetas), options)
    assert np.all(state.sigma >= 0.3 * (1 - 1e-12))
    assert np.any(state.sigma < 0.31)  # the optimum is reached, so the floor binds


def test_a_pycma_state_of_the_earlier_format_is_converted_on_read() -> None:
    stored = json.loads(OLD_STATE.read_text())
    strategy = get_strategy("cma-es")
    options = strategy.parse_options(stored["options"], 6, 3)
    old = SearchState.from_json(stored["state"])
    assert "pycma" in old.memory
    thetas = strategy.ask(old, np.random.default_rng(5), 6, options)
    covariance = np.array(stored["expected"]["covariance"])
    draws = strategy.ask(old, np.random.default_rng(6), 6000, options)
    np.testing.assert_allclose(np.cov(draws.T), covariance, rtol=0.1, atol=0.01)
    np.testing.assert_allclose(draws.mean(axis=0), stored["expected"]["mean"], atol=0.05)
    new, info = strategy.tell(old, thetas, objective(thetas), options)
    assert info.note == "converted from the pycma state format"
    assert "pycma" not in new.memory and new.memory["generation"] == 4
    assert np.all(np.isfinite(new.eta)) and np.all(np.isfinite(new.sigma))


def test_an_unreadable_pycma_state_restarts_from_eta_and_sigma() -> None:
    stored = json.loads(OLD_STATE.read_text())
    strategy = get_strategy("cma-es")
    options = strategy.parse_options(stored["options"], 6, 3)
    memory = {**stored["state"]["memory"], "pycma": "bm90IGEgcGlja2xl"}
    old = SearchState(stored["state"]["eta"], stored["state"]["sigma"], memory)
    thetas = strategy.ask(old, np.random.default_rng(5), 6, options)
    new, info = strategy.tell(old, thetas, objective(thetas), options)
    assert info.note is not None and "restarted from the stored η and σ" in info.note
    assert new.memory["generation"] == 1


def test_options_and_limits() -> None:
    strategy = get_strategy("cma-es")
    assert strategy.parse_options({}, 20, 3).to_json() == {"popsize": 20, "sigma_floor": 0.0}
    assert strategy.parse_options({"popsize": 20, "sigma_floor": 0.01}, 20, 3).popsize == 20
    with pytest.raises(ValueError, match=r"must equal n_per_iteration \(20\)"):
        strategy.parse_options({"popsize": 10}, 20, 3)
    with pytest.raises(ValueError, match=">= 3"):
        strategy.parse_options({}, 2, 3)
    options = strategy.parse_options({}, 5, 2)
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="sigma0 > 0"):
        strategy.init(np.zeros(2), np.array([1.0, 0.0]), options, rng)
    with pytest.raises(ValueError, match="eta0"):
        strategy.init(np.array([1e308, 0.0]), np.ones(2), options, rng)
    with pytest.raises(ValueError, match=r"\|eta0\| \+ 16·sigma0 < 1e\+32"):
        strategy.init(np.zeros(2), np.array([1e31, 1.0]), options, rng)


def test_an_experiment_stored_in_the_pycma_format_continues_over_http(
    client: httpx.Client, settings: Settings
) -> None:
    stored = json.loads(OLD_STATE.read_text())
    body = experiment_body(
        method="cma-es", param_names=["a", "b", "c"], eta0=[0.0] * 3, sigma0=[1.0] * 3
    )
    created = client.post("/api/experiments", json={**body, "n_per_iteration": 6})
    assert created.status_code == 201, created.text
    eid = created.json()["id"]
    with sqlite3.connect(settings.db_path) as db:  # as the earlier version stored it
        db.execute(
            "UPDATE experiments SET state = ? WHERE id = ?", (json.dumps(stored["state"]), eid)
        )
    lease = client.post(f"/api/experiments/{eid}/samples", json={"count": 6, "agent": "a"})
    for i, sample in enumerate(lease.json()["samples"]):
        r = client.post(f"/api/samples/{sample['id']}/result", json={"return": float(i)})
        assert r.status_code == 200, r.text
    update = client.get(f"/api/experiments/{eid}/history").json()[-1]
    assert update["note"] == "converted from the pycma state format"
    assert np.all(np.isfinite(update["eta"])) and np.all(np.isfinite(update["sigma"]))
    assert (
        client.post(f"/api/experiments/{eid}/samples", json={"count": 6, "agent": "a"}).json()[
            "next"
        ]
        == "work"
    )


def test_the_sigma_floor_rescales_the_covariance_the_next_samples_come_from() -> None:
    """The reported σ is clipped at the floor anyway; what the floor must change is C, which
    the stored decomposition carries to the next ask: each coordinate whose marginal SD
    σ_step·sqrt(C_ii) fell below the floor is scaled up to it exactly, the others are kept."""
    floor = 0.3
    strategy, options, state = make(raw={"sigma_floor": floor})
    free = get_strategy("cma-es").parse_options({}, 20, 3)
    bound = 0
    for i in range(30):
        thetas = strategy.ask(state, np.random.default_rng(i), 20, options)
        returns = objective(thetas)
        unfloored, _ = strategy.tell(state, thetas, returns, free)
        state, _ = strategy.tell(state, thetas, returns, options)
        sd = _marginal_sd(state)
        sd_free = _marginal_sd(unfloored)
        low = sd_free < floor
        bound += int(low.sum())
        np.testing.assert_allclose(sd[low], floor, rtol=1e-9)
        np.testing.assert_allclose(sd[~low], sd_free[~low], rtol=1e-9)
    assert bound > 0  # the optimum is reached, so the floor binds


def _marginal_sd(state: SearchState) -> Array:
    b = packed.unpack(state.memory["eigenvectors"], (state.dim, state.dim))
    d = np.asarray(state.memory["eigenvalues_sqrt"])
    return float(state.memory["step_size"]) * np.sqrt((b**2) @ (d**2))


def test_cma_es_refuses_a_zero_sigma0_a_theta_out_of_reach_and_a_told_theta_beyond_it() -> None:
    strategy = get_strategy("cma-es")
    options = strategy.parse_options({}, 20, 2)
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"^CMA-ES needs every sigma0 > 0 \(its covariance"):
        strategy.init(np.zeros(2), np.array([1.0, 0.0]), options, rng)
    with pytest.raises(ValueError, match=r"\(the library's bound on θ\); rescale the parameters$"):
        strategy.init(np.array([0.0, 1e32]), np.ones(2), options, rng)
    state = strategy.init(np.zeros(2), np.ones(2), options, rng)
    thetas = strategy.ask(state, rng, 20, options)
    thetas[3, 1] = 1e32
    with pytest.raises(ValueError, match=r"^CMA-ES needs every \|θ\| < 1e\+32$"):
        strategy.tell(state, thetas, objective(thetas), options)
