"""PGPE, Policy Gradients with Parameter-based Exploration (Sehnke et al. 2010, Algorithm 1).

The version without reward normalization. For a batch θ¹..θᴺ drawn from N(η, σ²):

    T_in = θ_iⁿ − η_i,          S_in = (T_in² − σ_i²) / σ_i,
    r_n  = R(hⁿ) − b,           b = mean_n R(hⁿ)   ("the average reward of the current rollout"),
    η ← η + α_η T r,            σ ← σ + α_σ S r,

sums over the samples (T r = Σ_n T_in r_n). T and S are σ_i² and σ_i times the log-likelihood
gradients of Eqs. 4 and 5; the learning rates absorb those factors and the 1/N. The paper's best
rates for the pendulum, α_η = 10⁻³ and α_σ = 10⁻⁴, are the defaults; the cart-pole used 10⁻⁴ and
10⁻⁵, the hardware runs 5·10⁻⁶ and 3·10⁻⁵ (standing up), 10⁻⁵ and 10⁻⁵ (approaching).

σ's additive step can overshoot below zero, and S divides by σ, so σ is floored after every
update at ``sigma_floor`` (default 10⁻⁶ in parameter units, must be > 0). The report gives
baseline = b, weights = r (each sample's signed coefficient in the gradient) and discarded = 0:
PGPE discards nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from server.strategies import options as opt
from server.strategies import scaling
from server.strategies.base import (
    SAMPLE_REACH,
    Array,
    SearchState,
    UpdateInfo,
    check_batch,
    floor_sigma,
)
from server.strategies.baselines import batch_mean
from server.strategies.gaussian import SeparableGaussian

GRADIENT_SIGMA_FLOOR = 1e-6


def alpha_eta(default: float = 1e-3) -> Any:
    return opt.number("the learning rate α_η of the mean", default, minimum=0.0)


def alpha_sigma(default: float = 1e-4) -> Any:
    return opt.number("the learning rate α_σ of the SD", default, minimum=0.0)


def gradient_floor() -> Any:
    return opt.sigma_floor(GRADIENT_SIGMA_FLOOR, positive=True)


@dataclass(frozen=True)
class PgpeOptions(opt.MethodOptions):
    """``alpha_eta``, ``alpha_sigma`` and the positive ``sigma_floor``."""

    alpha_eta: float = alpha_eta()
    alpha_sigma: float = alpha_sigma()
    sigma_floor: float = gradient_floor()


OVERFLOW = (
    "the step overflows (learning rates too large for returns of this size): distribution kept"
)


def usable(eta: Array, sigma: Array) -> bool:
    """η and σ are finite and θ = η + σz stays finite for any draw (|z| < SAMPLE_REACH)."""
    with np.errstate(over="ignore", invalid="ignore"):
        return bool(np.all(np.isfinite(np.abs(eta) + SAMPLE_REACH * sigma)))


def gradient_step(
    state: SearchState, eta: Array, sigma: Array, floor: float, note: str | None
) -> tuple[SearchState, str | None]:
    """The next state of a gradient method: the step, or the state kept if it overflowed."""
    sigma = floor_sigma(sigma, floor)
    if not usable(eta, sigma):
        return SearchState(state.eta, state.sigma, state.memory), OVERFLOW
    return SearchState(eta, sigma, state.memory), note


def scaled_deviations(state: SearchState, thetas: Array) -> tuple[Array, Array, Any]:
    """θ − η and σ per parameter in units of 2ᵉ (:mod:`scaling`), and those exponents e."""
    e = scaling.column_exponents(thetas, state.eta, state.sigma)
    t = scaling.down(thetas, e) - scaling.down(state.eta, e)
    return t, scaling.down(state.sigma, e), e


class Pgpe(SeparableGaussian[PgpeOptions]):
    name = "pgpe"
    summary = "PGPE (Sehnke et al. 2010), the paper's version: raw returns, fixed rates"
    requires_positive_returns = False
    options_type = PgpeOptions

    def tell(
        self, state: SearchState, thetas: Array, returns: Array, options: PgpeOptions
    ) -> tuple[SearchState, UpdateInfo]:
        theta_array, return_array = check_batch(
            state, thetas, returns, method=self.name, positive=False
        )
        e_r = scaling.exponent(return_array)
        returns_scaled = scaling.down(return_array, e_r)
        baseline = batch_mean(returns_scaled)
        r = returns_scaled - baseline  # in units of 2^e_r
        t, sigma, e = scaled_deviations(state, theta_array)  # in units of 2^e
        s = (t**2 - sigma**2) / sigma
        # the rates multiply in scaled units, before 2^(e_r + e): a step α·(T r) is finite
        # whenever it fits a float, even if T r alone does not, and a rate of 0 is a step of 0
        with np.errstate(over="ignore"):  # judged by gradient_step below
            new_eta = state.eta + np.ldexp(options.alpha_eta * (r @ t), e_r + e)
            new_sigma = state.sigma + np.ldexp(options.alpha_sigma * (r @ s), e_r + e)
        note = "all returns equal: zero gradient, distribution kept" if not np.any(r) else None
        new_state, note = gradient_step(state, new_eta, new_sigma, options.sigma_floor, note)
        info = UpdateInfo(scaling.up(r, e_r), 0, scaling.up_scalar(baseline, e_r), note)
        return new_state, info
