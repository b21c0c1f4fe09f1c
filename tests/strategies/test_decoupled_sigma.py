"""σ decoupled from the mean's greed (``k_sigma``, ``sigma_rate``) against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from server.strategies import get_strategy
from server.strategies.base import Array
from tests.strategies.test_reuse import PLAIN, _batch  # the guards off: Eq. 5's fit alone


def _cw(returns: Array, k: int) -> Array:
    """Eq. 5's CW weights ln(K + ½) − ln rank on the K best, normalized."""
    ranks = np.empty(returns.size)
    ranks[np.argsort(-returns)] = np.arange(1, returns.size + 1)
    w = np.where(ranks <= k, np.log(k + 0.5) - np.log(ranks), 0.0)
    out: Array = w / w.sum()
    return out


@pytest.mark.parametrize("name", ["ephe-cw-mirrored", "ephe-iw-cw"])
@pytest.mark.parametrize("k_sigma", [10, 20])
def test_sigma_is_the_k_sigma_elites_spread_about_the_k_elites_mean(
    name: str, k_sigma: int
) -> None:
    state, thetas, returns = _batch(3)
    strategy = get_strategy(name)
    options = strategy.parse_options({**PLAIN, "k": 5, "k_sigma": k_sigma}, 20, 4)
    new, info = strategy.tell(state, thetas, returns, options)
    p, p_sigma = _cw(returns, 5), _cw(returns, k_sigma)
    eta = p @ thetas
    np.testing.assert_allclose(new.eta, eta, rtol=1e-12)
    np.testing.assert_allclose(new.sigma, np.sqrt(p_sigma @ (thetas - eta) ** 2), rtol=1e-12)
    # the report is the mean's weighting: K = 5 elites, 15 discarded
    np.testing.assert_allclose(info.weights, p, rtol=1e-12)
    assert info.discarded == 15
    # the mean is K = 5's whatever K_σ
    narrow = strategy.tell(state, thetas, returns, strategy.parse_options({**PLAIN, "k": 5}, 20, 4))
    np.testing.assert_array_equal(narrow[0].eta, new.eta)


def test_k_sigma_null_or_equal_to_k_is_the_plain_update_bit_for_bit() -> None:
    state, thetas, returns = _batch(5)
    strategy = get_strategy("ephe-cw-mirrored")
    plain = strategy.tell(state, thetas, returns, strategy.parse_options({}, 20, 4))[0]
    for raw in ({"k_sigma": None}, {"k_sigma": 10}, {"sigma_rate": 1.0}):
        options = strategy.parse_options(raw, 20, 4)
        assert strategy.tell(state, thetas, returns, options)[0] == plain, raw


@pytest.mark.parametrize("c", [0.2, 0.5, 0.9])
def test_sigma_rate_smooths_the_variance_as_cma_es_c_mu(c: float) -> None:
    state, thetas, returns = _batch(8)
    strategy = get_strategy("ephe-cw-mirrored")
    full = strategy.tell(state, thetas, returns, strategy.parse_options(PLAIN, 20, 4))[0]
    options = strategy.parse_options({**PLAIN, "sigma_rate": c}, 20, 4)
    new = strategy.tell(state, thetas, returns, options)[0]
    np.testing.assert_array_equal(new.eta, full.eta)  # the mean is untouched
    expected = np.sqrt((1.0 - c) * state.sigma**2 + c * full.sigma**2)
    np.testing.assert_allclose(new.sigma, expected, rtol=1e-12)


def test_decoupled_defaults_are_off_and_resolved() -> None:
    for name in ("ephe-cw-mirrored", "ephe-iw-cw", "ephe-iw-k"):
        stored = get_strategy(name).parse_options({}, 20, 4).to_json()
        assert stored["k_sigma"] is None and stored["sigma_rate"] == 1.0
    assert get_strategy("ephe-iw-ab-mean").parse_options({}, 20, 4).to_json()["sigma_rate"] == 1.0
    with pytest.raises(ValueError, match=r"'k_sigma'.*n_per_iteration"):
        get_strategy("ephe-cw-mirrored").parse_options({"k_sigma": 21}, 20, 4)
    with pytest.raises(ValueError, match="'sigma_rate'"):
        get_strategy("ephe-cw-mirrored").parse_options({"sigma_rate": 0.0}, 20, 4)
