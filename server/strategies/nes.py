"""NES, Natural Evolution Strategies, separable form (Wierstra et al. 2014, SNES).

The search distribution is PGPE's, θ_i ~ N(η_i, σ_i²); NES follows the *natural* gradient of the
expected return J = E[R]. In the coordinates (η_i, λ_i = log σ_i) with s_i = (θ_i − η_i)/σ_i:

    ∂ log p / ∂η_i = s_i / σ_i,        ∂ log p / ∂λ_i = s_i² − 1.

The Fisher information of a separable Gaussian in these coordinates is diagonal:
F_ηη = E[s²]/σ² = 1/σ², F_λλ = E[(s² − 1)²] = 2, F_ηλ = E[s(s² − 1)]/σ = 0 (odd moments of a
standard normal vanish). The vanilla gradient estimate is ∇J ≈ Σ_k u_k ∇ log p(θ_k), so the
natural gradient F⁻¹∇J is σ_i² · Σ_k u_k s_ik/σ_i = σ_i Σ_k u_k s_ik for η_i and
½ Σ_k u_k (s_ik² − 1) for λ_i. A step of α along it gives

    η ← η + α_η σ Σ_k u_k s_k,        σ ← σ exp(½ α_σ Σ_k u_k (s_k² − 1)),

σ's step multiplicative, so it cannot cross zero.

Utilities (option ``utilities``):

* ``"raw"`` (default): u_k = R_k − mean R, the natural gradient of the expected return itself,
  with the mean as the variance-reducing baseline. The paper tuned NES over the same grid of
  learning rates as PGPE (10⁻² … 10⁻⁵), which suits raw returns; defaults α_η = 10⁻³,
  α_σ = 10⁻⁴ as for PGPE.
* ``"rank"``: SNES fitness shaping, u_k = max(0, log(N/2 + 1) − log k)/Σ_j max(0, …) − 1/N for
  rank k (1 = best, ties share), summing to 0 and invariant to monotone transformations of R.

``sigma_floor`` (default 10⁻⁶, must be > 0) bounds σ after every update, since s divides by σ.
The report gives weights = u, discarded = 0, baseline = mean R for raw utilities, None for rank.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from server.strategies import options as opt
from server.strategies import scaling
from server.strategies.base import (
    Array,
    SearchState,
    UpdateInfo,
    check_batch,
)
from server.strategies.baselines import batch_mean
from server.strategies.gaussian import SeparableGaussian
from server.strategies.pgpe import (
    alpha_eta,
    alpha_sigma,
    gradient_floor,
    gradient_step,
    scaled_deviations,
)
from server.strategies.ranking import tie_averaged

UTILITIES = ("raw", "rank")


def rank_utilities(returns: Array) -> Array:
    """SNES's fitness shaping: log-rank utilities of the better half, centred to Σ u = 0."""
    returns = np.asarray(returns, dtype=np.float64)
    n = returns.size
    if np.all(returns == returns[0]):
        return np.zeros(n)  # exactly: the centred mean of the shared ranks is 0 up to rounding
    raw = np.maximum(0.0, np.log(n / 2 + 1) - np.log(np.arange(1, n + 1)))
    per_rank = raw / raw.sum() - 1.0 / n
    return tie_averaged(returns, per_rank)


@dataclass(frozen=True)
class NesOptions(opt.MethodOptions):
    alpha_eta: float = alpha_eta()
    alpha_sigma: float = alpha_sigma()
    utilities: str = opt.choice(
        "raw: R − mean R; rank: SNES's log-rank utilities", "raw", UTILITIES
    )
    sigma_floor: float = gradient_floor()


def snes_sigma_rate(dim: int) -> float:
    """SNES's default rate of log σ, (3 + ln L)/(5 √L) (Schaul et al. 2011)."""
    return (3.0 + math.log(dim)) / (5.0 * math.sqrt(dim))


@dataclass(frozen=True)
class SnesOptions(opt.MethodOptions):
    alpha_eta: float = opt.number("the learning rate of the mean, SNES's 1", 1.0, minimum=0.0)
    alpha_sigma: float | None = opt.number(
        "the learning rate of log σ; null: SNES's (3 + ln L)/(5 √L)",
        None,
        minimum=0.0,
        nullable=True,
    )
    utilities: str = opt.choice(
        "rank: SNES's log-rank utilities; raw: R − mean R", "rank", UTILITIES
    )
    sigma_floor: float = gradient_floor()


class Nes(SeparableGaussian[Any]):
    name = "nes"
    summary = "separable NES (Wierstra et al. 2014), the paper's version: fixed rates"
    requires_positive_returns = False
    options_type: type[Any] = NesOptions

    def sigma_rate(self, options: Any, dim: int) -> float:
        return float(options.alpha_sigma)

    def tell(
        self, state: SearchState, thetas: Array, returns: Array, options: Any
    ) -> tuple[SearchState, UpdateInfo]:
        theta_array, return_array = check_batch(
            state, thetas, returns, method=self.name, positive=False
        )
        baseline: float | None
        e_r = 0
        if options.utilities == "rank":
            u = rank_utilities(return_array)
            baseline = None
        else:
            e_r = scaling.exponent(return_array)
            returns_scaled = scaling.down(return_array, e_r)
            baseline = batch_mean(returns_scaled)
            u = returns_scaled - baseline  # in units of 2^e_r
        t, sigma_scaled, e = scaled_deviations(state, theta_array)
        s = t / sigma_scaled  # (θ − η)/σ, the same in any units
        eta, sigma = state.eta, state.sigma
        alpha_sigma = self.sigma_rate(options, state.dim)
        # the rates multiply in scaled units (σ in units of 2^e), as in PGPE: every factor
        # but the rate is finite there, so a rate of 0 is a step of 0, never 0·∞
        with np.errstate(over="ignore"):  # judged by gradient_step below
            new_eta = eta + np.ldexp(options.alpha_eta * sigma_scaled * (u @ s), e_r + e)
            log_step = np.ldexp(0.5 * alpha_sigma * (u @ (s**2 - 1.0)), e_r)
            new_sigma = sigma * np.exp(log_step)
        note = "all returns equal: zero gradient, distribution kept" if not np.any(u) else None
        new_state, note = gradient_step(state, new_eta, new_sigma, options.sigma_floor, note)
        reported = scaling.up_scalar(baseline, e_r)
        return new_state, UpdateInfo(scaling.up(u, e_r), 0, reported, note)


class Snes(Nes):
    """SNES with its own defaults: rank utilities, α_η = 1, α_σ = (3 + ln L)/(5 √L)."""

    name = "snes"
    summary = "SNES (Schaul et al. 2011): rank utilities and its own default rates, no sweep"
    options_type = SnesOptions

    def sigma_rate(self, options: Any, dim: int) -> float:
        rate = options.alpha_sigma
        return snes_sigma_rate(dim) if rate is None else float(rate)
