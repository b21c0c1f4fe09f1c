"""EPHE's weightings over a pool of samples that carry importance weights.

The reuse methods (:mod:`server.strategies.reuse`) update from the current batch plus samples of
earlier iterations, each with a self-normalized importance weight ``v`` (Σ v = N, the batch
size, so that one current sample counts 1 when nothing is reused). Every weighting of
:mod:`server.strategies.ephe` is restated here in terms of importance *mass* instead of sample
counts, so that with no history (all v = 1) each reduces exactly to its batch form:

* ``ab-mean``: b = Σ v R / Σ v, the importance-weighted mean return (Eq. 6);
* ``ab-sd``: b = mean − m·SD with the weighted SD (ddof-corrected by the effective size);
* ``fixed``: b = the return at which the mass of the better samples reaches ``keep``;
* ``k``: R on the samples whose better mass is below K (the K best of a batch);
* ``cw``: CMA-ES's ``ln(K + ½) − ln ρ`` with ρ the sample's rank in batch units;
* ``rw``: REPS weights with the base distribution q ∝ v on the elite mass K.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# scipy.optimize and scipy.special are imported in the functions that use them: importing
# them is 0.8 s of every server's start, which a lab without a REPS-weighted method never needs.
from server.strategies.base import Array
from server.strategies.ranking import descending_order

WEIGHTINGS = ("ab-mean", "ab-sd", "fixed", "k", "cw", "rw")


@dataclass(frozen=True)
class Pooled:
    """The pool's returns ``R`` (M,) and importance weights ``v`` (M,), Σ v = N."""

    returns: Array
    v: Array

    def mass_above(self) -> Array:
        """Per sample: the importance mass of the samples strictly better, in batch units.

        Tied returns share the position of their group (its first member's mass above).
        """
        order = descending_order(self.returns)
        ranked = self.returns[order]
        before = np.concatenate(([0.0], np.cumsum(self.v[order])[:-1]))
        new_group = np.concatenate(([True], ranked[1:] != ranked[:-1]))
        group_start = np.maximum.accumulate(np.where(new_group, np.arange(ranked.size), 0))
        out = np.empty_like(self.returns)
        out[order] = before[group_start]
        return out

    def rank_return(self, mass: float) -> float:
        """The return of the best sample whose better mass is at least ``mass`` (else the worst).

        With v = 1 and ``mass = keep − 1`` this is the keep-th best return.
        """
        above = self.mass_above()
        candidates = self.returns[above >= mass - 1e-9]
        return float(np.max(candidates)) if candidates.size else float(np.min(self.returns))

    def mean(self) -> float:
        return float(np.sum(self.v * self.returns) / np.sum(self.v))

    def sd(self) -> float:
        p = self.v / np.sum(self.v)
        var = float(np.sum(p * (self.returns - self.mean()) ** 2))
        ess = 1.0 / float(np.sum(p**2))
        return math.sqrt(var * ess / (ess - 1.0)) if ess > 1.0 else 0.0


def baseline_of(pool: Pooled, weighting: str, m: float, keep: int) -> float | None:
    """The baseline in return units of the baseline weightings, None for the others."""
    if weighting == "ab-mean":
        return pool.mean()
    if weighting == "ab-sd":
        return pool.mean() - m * pool.sd()
    if weighting == "fixed":
        return pool.rank_return(keep - 1.0)
    return None


def raw_weights(pool: Pooled, weighting: str, k: int, baseline: float | None) -> Array:
    """Non-negative weights per pooled sample *before* the importance weights multiply them."""
    if baseline is not None:
        return np.maximum(0.0, pool.returns - baseline)
    above = pool.mass_above()
    if weighting == "k":
        return np.where(above < k - 1e-9, pool.returns, 0.0)
    if weighting == "cw":
        rho = above + 1.0
        return np.where(above < k - 1e-9, np.maximum(0.0, np.log(k + 0.5) - np.log(rho)), 0.0)
    raise ValueError(f"unknown weighting {weighting!r}; known: {', '.join(WEIGHTINGS)}")


def reps_pooled(pool: Pooled, k: int | None, epsilon: float) -> tuple[Array, float | None]:
    """REPS weights p ∝ q exp(R/η_T) with q ∝ v on the elite mass, KL(p ‖ q) = ε.

    Returns p (Σ = 1, importance weights included) and the temperature in return units.
    Solved on the pool sorted best first and mapped back, so that the sample order does not
    change even the last bit (as :func:`server.strategies.reps.reps_weights`).
    """
    order = descending_order(pool.returns)
    ranked, temperature = _reps_sorted(Pooled(pool.returns[order], pool.v[order]), k, epsilon)
    weights = np.empty_like(ranked)
    weights[order] = ranked
    return weights, temperature


def _reps_sorted(pool: Pooled, k: int | None, epsilon: float) -> tuple[Array, float | None]:
    from scipy.optimize import minimize_scalar
    from scipy.special import logsumexp

    elite = np.ones(pool.returns.size, dtype=bool) if k is None else pool.mass_above() < k - 1e-9
    q = np.where(elite, pool.v, 0.0)
    q = q / q.sum()
    inside = q > 0
    top = float(np.max(pool.returns[inside]))
    spread = top - float(np.min(pool.returns[inside]))
    if spread == 0.0:
        return q, None
    scaled = np.where(inside, (pool.returns - top) / spread, 0.0)
    log_q = np.log(np.where(inside, q, 1.0))

    def weights_at(t: float) -> Array:
        logits = np.where(inside, scaled / t + log_q, -np.inf)
        out: Array = np.exp(logits - float(logsumexp(logits)))
        return out

    def objective(log_t: float) -> float:
        t = math.exp(log_t)
        return t * epsilon + t * float(logsumexp(scaled[inside] / t, b=q[inside]))

    # the same bracket argument as server.strategies.reps: returns span [−1, 0]
    result = minimize_scalar(
        objective,
        bounds=(-25.0, math.log(1.0 / math.sqrt(epsilon)) + 3.0),
        method="bounded",
        options={"xatol": 1e-10, "maxiter": 500},
    )
    t = math.exp(float(result.x))
    return weights_at(t), t * spread
