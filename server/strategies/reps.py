"""EPHE-RW: EPHE weighted by episodic REPS (Peters et al. 2010; Kupcsik et al. 2013).

The paper's weights are ``w_k = exp(R_k / η)`` with the temperature η > 0 minimizing the dual

    g(η) = η ε + η log( Σ_k (1/N) exp(R_k / η) ),

ε the bound on KL(p ‖ uniform), 0.1 in the paper. We call the temperature η_T (η is the
distribution's mean elsewhere). The paper selects "K = 10 elites for EPHE-CW, EPHE-RW and
EPHE-K"; here the elite set is the base distribution q of the dual and of the KL bound: q = 1/K
on the K best (a tie straddling rank K shares its slots, see :mod:`ranking`), 0 elsewhere, or
q = 1/N with ``k = None``. Then

    g(η) = η ε + η log Σ_k q_k exp(R_k / η),   p_k ∝ q_k exp(R_k / η),

and g'(η) = ε − KL(p ‖ q): the optimum is where the weights meet the KL bound with equality.

Numerics (the paper used MATLAB's fminunc): returns are shifted by their maximum and scaled by
their spread, which leaves p unchanged, and g is minimized over log η with scipy's bounded
Brent method on a bracket that contains the optimum. Works for any sign of R.

Degenerate cases: if every elite return is equal, p = q for every η (uniform weights, no
temperature). If ε is at least the largest divergence p can reach (all mass on the best
returns, −log q(best)), g decreases all the way to η → 0: all weight goes to the best sample(s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# scipy.optimize and scipy.special are imported in the functions that use them: importing
# them is 0.8 s of every server's start, which a lab without a REPS-weighted method never needs.
from server.strategies.base import Array
from server.strategies.ranking import descending_order, elite_membership


@dataclass(frozen=True)
class RepsWeights:
    weights: Array  # (N,) p, Σ = 1, 0 outside the elite set
    temperature: float | None  # η_T in return units; None when it is undetermined (all equal)
    note: str | None = None


def base_distribution(returns: Array, k: int | None) -> Array:
    """q: uniform over the K best (all N with ``k = None``)."""
    returns = np.asarray(returns, dtype=np.float64)
    if k is None:
        return np.full(returns.size, 1.0 / returns.size)
    return elite_membership(returns, k) / k


def kl_divergence(p: Array, q: Array) -> float:
    """KL(p ‖ q) = Σ p log(p / q) over p > 0 (p must vanish where q does)."""
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    support = p > 0
    return float(np.sum(p[support] * np.log(p[support] / q[support])))


def dual(temperature: float, returns: Array, epsilon: float, base: Array) -> float:
    """g(η_T) in return units, evaluated with the max-return shift."""
    from scipy.special import logsumexp

    returns = np.asarray(returns, dtype=np.float64)
    inside = base > 0
    top = float(np.max(returns[inside]))
    shifted = (returns[inside] - top) / temperature
    return float(temperature * epsilon + top + temperature * logsumexp(shifted, b=base[inside]))


def _weights_at(scaled: Array, base: Array, temperature: float) -> Array:
    from scipy.special import logsumexp

    logits = np.where(base > 0, scaled / temperature, -np.inf)
    logits = logits + np.log(np.where(base > 0, base, 1.0))
    weights: Array = np.exp(logits - float(logsumexp(logits)))
    return weights


def reps_weights(returns: Array, epsilon: float, k: int | None) -> RepsWeights:
    """The REPS weights of one batch and the temperature that makes them meet the KL bound.

    Computed on the returns sorted best first and mapped back, so the temperature found does
    not depend, even in its last bit, on the order the samples came in.
    """
    returns = np.asarray(returns, dtype=np.float64)
    if not epsilon > 0:
        raise ValueError(f"epsilon must be > 0, got {epsilon}")
    order = descending_order(returns)
    ranked = _reps_sorted(returns[order], epsilon, k)
    weights = np.empty_like(returns)
    weights[order] = ranked.weights
    return RepsWeights(weights, ranked.temperature, ranked.note)


def _reps_sorted(returns: Array, epsilon: float, k: int | None) -> RepsWeights:
    from scipy.optimize import minimize_scalar
    from scipy.special import logsumexp

    base = base_distribution(returns, k)
    inside = base > 0
    top = float(np.max(returns[inside]))
    spread = top - float(np.min(returns[inside]))
    if spread == 0.0:
        return RepsWeights(base.copy(), None, "all elite returns equal: uniform REPS weights")

    best = inside & (returns == top)
    reachable = -math.log(float(np.sum(base[best])))  # KL when all mass sits on the best
    if epsilon >= reachable:
        weights = np.where(best, base, 0.0)
        return RepsWeights(
            weights / weights.sum(),
            0.0,
            f"KL bound {epsilon!r} >= the largest reachable divergence {reachable:.6g}: "
            "all weight on the best sample",
        )

    # scale-free: returns in units of their spread, best at 0, so η_T is found near 1
    scaled = np.where(inside, (returns - top) / spread, 0.0)
    below_top = -scaled[inside & ~best]
    gap = float(np.min(below_top))  # distance from the best to the next-best return, (0, 1]
    # KL(η) = `reachable` > ε to machine precision at η = gap·e⁻¹⁰, and KL ≤ 1/(8η²) for
    # returns spanning [−1, 0] (Hoeffding's lemma), < ε/3000 at the upper end: the optimum
    # (KL = ε, g' = 0) lies inside this bracket of log η
    lo = math.log(gap) - 10.0
    hi = math.log(1.0 / math.sqrt(epsilon)) + 3.0

    def objective(log_temperature: float) -> float:
        t = math.exp(log_temperature)
        return t * epsilon + t * float(logsumexp(scaled[inside] / t, b=base[inside]))

    result = minimize_scalar(
        objective, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12, "maxiter": 500}
    )
    scaled_temperature = math.exp(float(result.x))
    return RepsWeights(_weights_at(scaled, base, scaled_temperature), scaled_temperature * spread)
