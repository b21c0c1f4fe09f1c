"""EPHE's weightings over an importance-weighted pool (server/strategies/pooled.py) on a tiny
pool worked out by hand: the mass above each sample with ties, the rank return at its bound,
the weighted mean and SD, each weighting's baseline and weights, and the REPS weights."""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.strategies.pooled import Pooled, baseline_of, raw_weights, reps_pooled

#: R = (3, 1, 3, 2) with v = (1, 2, ½, ½): best first the order is 0, 2 (tied), 3, 1, so the
#: mass strictly above each is 0, 1 + ½ + ½ = 2, 0 (its tie's), 1 + ½ = 1.5
POOL = Pooled(np.array([3.0, 1.0, 3.0, 2.0]), np.array([1.0, 2.0, 0.5, 0.5]))
ABOVE = [0.0, 2.0, 0.0, 1.5]
#: Σ v R / Σ v = (3 + 2 + 1.5 + 1) / 4
MEAN = 7.5 / 4


def test_the_mass_above_each_sample_with_ties_sharing_their_groups() -> None:
    np.testing.assert_array_equal(POOL.mass_above(), ABOVE)
    # three tied at the top then one: the tie's mass above is 0, the last one's is theirs
    tied = Pooled(np.array([1.0, 5.0, 5.0, 5.0]), np.array([1.0, 0.25, 0.5, 2.0]))
    np.testing.assert_array_equal(tied.mass_above(), [2.75, 0.0, 0.0, 0.0])


@pytest.mark.parametrize(
    ("mass", "expected"),
    [
        (0.0, 3.0),  # every sample has at least 0 above: the best
        (1.0, 2.0),  # above ≥ 1: samples 3 (1.5) and 1 (2); the better is R = 2
        (1.5, 2.0),  # at the bound exactly
        (1.5 + 5e-10, 2.0),  # within the tolerance of the bound
        (1.6, 1.0),  # only sample 1 has 2 above
        (2.0, 1.0),
        (2.5, 1.0),  # nobody has that much above: the worst return
    ],
)
def test_the_rank_return_is_the_best_with_at_least_that_mass_above(
    mass: float, expected: float
) -> None:
    assert POOL.rank_return(mass) == expected


def test_the_worst_return_when_no_sample_has_the_mass_above() -> None:
    pool = Pooled(np.array([4.0, -1.0, 2.0]), np.ones(3))
    assert pool.rank_return(3.0) == -1.0


def test_the_weighted_mean_and_the_reliability_weighted_sd() -> None:
    assert POOL.mean() == pytest.approx(MEAN, rel=1e-15)
    # the unbiased SD with reliability weights: Σ v (R − μ)² / (V₁ − V₂/V₁), V₁ = Σ v,
    # V₂ = Σ v² (= 1 − Σp² normalised: the ddof of the effective size)
    r, v = POOL.returns, POOL.v
    v1, v2 = float(v.sum()), float((v**2).sum())
    var = float(np.sum(v * (r - MEAN) ** 2)) / (v1 - v2 / v1)
    assert var == pytest.approx(27.5 / 21, rel=1e-15)
    assert POOL.sd() == pytest.approx(math.sqrt(var), rel=1e-14)
    # with v = 1 it is the sample SD (ddof 1)
    plain = Pooled(np.array([1.0, 2.0, 4.0, 7.0]), np.ones(4))
    assert plain.sd() == pytest.approx(float(np.std(plain.returns, ddof=1)), rel=1e-14)
    assert plain.mean() == 3.5


def test_the_sd_of_a_pool_worth_one_sample_is_zero() -> None:
    # the effective size 1/Σp² is exactly 1: no spread can be estimated
    assert Pooled(np.array([1.0, 9.0, 5.0]), np.array([3.0, 0.0, 0.0])).sd() == 0.0


def test_each_weightings_baseline() -> None:
    assert baseline_of(POOL, "ab-mean", 1.0, 2) == pytest.approx(MEAN, rel=1e-15)
    sd = POOL.sd()
    assert baseline_of(POOL, "ab-sd", 2.0, 2) == pytest.approx(MEAN - 2.0 * sd, rel=1e-14)
    # fixed: the return with keep − 1 of mass above it
    assert baseline_of(POOL, "fixed", 1.0, 2) == 2.0
    assert baseline_of(POOL, "fixed", 1.0, 3) == 1.0
    for weighting in ("k", "cw", "rw"):
        assert baseline_of(POOL, weighting, 1.0, 2) is None


def test_baseline_weights_are_the_returns_above_it() -> None:
    np.testing.assert_array_equal(raw_weights(POOL, "ab-mean", 2, 1.5), [1.5, 0.0, 1.5, 0.5])


def test_k_weights_are_the_returns_of_less_than_k_mass_above() -> None:
    # K = 2: samples 0, 2 (0 above) and 3 (1.5 above); sample 1 has exactly 2 above: out
    np.testing.assert_array_equal(raw_weights(POOL, "k", 2, None), [3.0, 0.0, 3.0, 2.0])
    # K = 1: only the tied best
    np.testing.assert_array_equal(raw_weights(POOL, "k", 1, None), [3.0, 0.0, 3.0, 0.0])


def test_cw_weights_are_cma_es_rank_weights_in_mass_units() -> None:
    # ρ = mass above + 1 = (1, 3, 1, 2.5); ln(K + ½) − ln ρ on mass above < K, else 0
    np.testing.assert_allclose(
        raw_weights(POOL, "cw", 3, None),
        [math.log(3.5), math.log(3.5 / 3), math.log(3.5), math.log(3.5 / 2.5)],
        rtol=1e-15,
    )
    # K = 2: sample 1 (2 above) is out; sample 3's ln(2.5) − ln(2.5) is 0
    np.testing.assert_allclose(
        raw_weights(POOL, "cw", 2, None), [math.log(2.5), 0.0, math.log(2.5), 0.0], atol=1e-15
    )


def test_an_unknown_weighting_is_refused_by_name() -> None:
    with pytest.raises(ValueError) as refused:
        raw_weights(POOL, "median", 2, None)
    assert str(refused.value) == (
        "unknown weighting 'median'; known: ab-mean, ab-sd, fixed, k, cw, rw"
    )


def _check_reps(p: np.ndarray, q: np.ndarray, returns: np.ndarray, t: float, eps: float) -> None:
    """p ∝ q exp(R / T) on q's support, Σ p = 1, KL(p ‖ q) = ε."""
    inside = q > 0
    assert p.sum() == pytest.approx(1.0, rel=1e-14)
    assert np.all(p[~inside] == 0)
    shift = np.log(p[inside] / q[inside]) - returns[inside] / t
    np.testing.assert_allclose(shift, shift[0], atol=1e-9)
    kl = float(np.sum(p[inside] * np.log(p[inside] / q[inside])))
    assert kl == pytest.approx(eps, rel=1e-6)


def test_reps_weights_meet_the_kl_bound_over_all_samples() -> None:
    returns = np.array([2.0, -1.0, 5.0, 0.5, 3.0])
    v = np.array([0.5, 1.0, 2.0, 1.0, 0.5])
    p, t = reps_pooled(Pooled(returns, v), None, 0.3)
    assert t is not None and t > 0
    _check_reps(p, v / v.sum(), returns, t, 0.3)


def test_reps_weights_on_the_elite_mass() -> None:
    # best first the samples are 2, 4, 0, 3, 1 with v 2, ½, ½, 1, 1: above = 0, 2, 2.5, 3, 4,
    # so at K = 2 only sample 2 is elite (sample 4 has exactly 2 above)
    returns = np.array([2.0, -1.0, 5.0, 0.5, 3.0])
    v = np.array([0.5, 1.0, 2.0, 1.0, 0.5])
    p, t = reps_pooled(Pooled(returns, v), 2, 0.3)
    np.testing.assert_array_equal(p, [0.0, 0.0, 1.0, 0.0, 0.0])
    assert t is None  # one return in the elite set: no spread, q itself
    # K = 3: samples 2, 4, 0 (above 0, 2, 2.5) with q ∝ (2, ½, ½)
    p, t = reps_pooled(Pooled(returns, v), 3, 0.05)
    assert t is not None
    q = np.array([0.5, 0.0, 2.0, 0.0, 0.5]) / 3.0
    _check_reps(p, q, returns, t, 0.05)


def test_reps_weights_of_equal_returns_are_the_base_distribution() -> None:
    p, t = reps_pooled(Pooled(np.full(3, 4.0), np.array([1.0, 2.0, 1.0])), None, 0.1)
    assert t is None
    np.testing.assert_array_equal(p, [0.25, 0.5, 0.25])


def test_reps_temperature_is_in_return_units() -> None:
    returns = np.array([2.0, -1.0, 5.0, 0.5, 3.0])
    v = np.array([0.5, 1.0, 2.0, 1.0, 0.5])
    p, t = reps_pooled(Pooled(returns, v), None, 0.3)
    p10, t10 = reps_pooled(Pooled(10.0 * returns + 7.0, v), None, 0.3)
    assert t is not None and t10 is not None
    assert t10 == pytest.approx(10.0 * t, rel=1e-6)
    np.testing.assert_allclose(p10, p, rtol=1e-6)


def test_ties_below_the_top_share_their_groups_mass_above() -> None:
    pool = Pooled(np.array([3.0, 2.0, 2.0, 1.0, 2.0]), np.array([1.0, 1.0, 0.5, 1.0, 2.0]))
    np.testing.assert_array_equal(pool.mass_above(), [0.0, 1.0, 1.0, 4.5, 1.0])


def test_the_sd_of_two_equal_samples_is_their_sample_sd() -> None:
    # the effective size is 2 exactly: ddof 1 over two samples, not "too few"
    assert Pooled(np.array([1.0, 3.0]), np.ones(2)).sd() == pytest.approx(math.sqrt(2.0))
    # between one and two samples' worth: still a spread
    v = np.array([1.0, 0.25])
    uneven = Pooled(np.array([1.0, 3.0]), v)
    var = float(v @ (uneven.returns - uneven.mean()) ** 2) / (1.25 - 1.0625 / 1.25)
    assert uneven.sd() == pytest.approx(math.sqrt(var), rel=1e-14)


def test_reps_weights_meet_a_small_kl_bound() -> None:
    # ε = 10⁻³ needs a temperature far above the spread: the bracket must reach it
    returns = np.array([2.0, -1.0, 5.0, 0.5, 3.0])
    v = np.array([0.5, 1.0, 2.0, 1.0, 0.5])
    p, t = reps_pooled(Pooled(returns, v), None, 1e-3)
    assert t is not None and t > 6.0
    _check_reps(p, v / v.sum(), returns, t, 1e-3)


def test_reps_weights_do_not_depend_on_an_offset_of_the_returns() -> None:
    # 10¹² + small integers are exact, and so are their differences from the best
    returns = np.array([2.0, -1.0, 5.0, 0.5, 3.0])
    v = np.array([0.5, 1.0, 2.0, 1.0, 0.5])
    p, t = reps_pooled(Pooled(returns, v), None, 0.3)
    far, t_far = reps_pooled(Pooled(returns + 1e12, v), None, 0.3)
    assert t is not None and t_far is not None
    np.testing.assert_allclose(far, p, rtol=1e-9)
    assert t_far == pytest.approx(t, rel=1e-9)
