"""EPHE with importance-weighted reuse of earlier iterations' samples (the paper's Discussion).

The paper names sample reuse as its first remedy for the cost of episodes (IW-PGPE, Zhao et al.
2013; IW-RWR, Hachiya et al. 2011). Each ``ephe-iw-*`` method updates from the current batch
plus the samples of the last H iterations (option ``history``, kept in the search state's
memory with the distribution each was drawn from):

1. importance ratio r = p(θ | η, σ) / p(θ | η_j, σ_j), the current search distribution over the
   one the sample was drawn from (r = 1 for the current batch);
2. truncated at √M over the M pooled samples (Ionides' truncated importance sampling, 2008,
   with the current batch's exact ratio 1 in place of the mean ratio, which one stale sample
   with an astronomic ratio would dominate), so that no stale sample counts more than √M
   current ones, and self-normalized to Σ v = N;
3. the method's weighting computed over the pool in importance mass (:mod:`pooled`), times v;
4. the collapse guards of :mod:`trust` (effective number of kept samples, a KL bound on the
   step, a σ floor relative to σ₀); then Eq. 5's closed-form fit.

With ``history = 0`` and the guards off each method is its batch counterpart. The update's
``weights`` are those of the current batch's samples in the pooled fit (they sum to the batch's
share, < 1 when history carries weight); ``discarded`` counts the current batch's zero weights;
the note states the reuse, the effective sample size of v and the guards that acted; the
memory's ``last_update`` carries the same numbers.

Late results (a second return of a θ whose iteration closed without it, posted by an agent
whose lease had expired) are refused by the service and kept on record; the next update passes
them in (:func:`with_late`, from :mod:`server.iteration`) as one more pool entry per origin
iteration, drawn from that iteration's distribution, so they enter step 1 like the history
does. They are used in that one update only and never counted as the batch's samples.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, Generic, Self, TypeVar

import numpy as np

from server.strategies import options as opt
from server.strategies.base import Array, SearchState, UpdateInfo, check_batch
from server.strategies.ephe import EM_SIGMA_FLOOR, EmOptions
from server.strategies.gaussian import SeparableGaussian, weighted_fit
from server.strategies.pooled import Pooled, baseline_of, raw_weights, reps_pooled
from server.strategies.trust import bounded_step, effective_number, temper


def log_density(thetas: Array, eta: Array, sigma: Array) -> Array:
    """log N(θ | η, σ²) per row, up to the constant every separable Gaussian of size L shares."""
    z = (thetas - eta) / sigma
    out: Array = -np.sum(np.log(sigma)) - 0.5 * np.sum(z**2, axis=1)
    return out


def importance_weights(
    state: SearchState, thetas: Array, returns: Array
) -> tuple[Array, Array, Array, float]:
    """The pool — current batch first — as θ (M, L), R (M,), weights v (Σ v = N), ESS of v."""
    n = thetas.shape[0]
    rows, rets, logs = [thetas], [returns], [np.zeros(n)]
    entries = [*state.memory.get("history", []), *state.memory.get("late", [])]
    for entry in entries if np.all(state.sigma > 0) else []:
        old_sigma = np.asarray(entry["sigma"], dtype=np.float64)
        if not np.all(old_sigma > 0):
            continue  # a collapsed distribution has no density to divide by
        old = np.asarray(entry["thetas"], dtype=np.float64)
        rows.append(old)
        rets.append(np.asarray(entry["returns"], dtype=np.float64))
        logs.append(
            log_density(old, state.eta, state.sigma)
            - log_density(old, np.asarray(entry["eta"], dtype=np.float64), old_sigma)
        )
    # a current sample's ratio is exactly 1: no stale sample may weigh more than √M of them
    r = np.exp(np.minimum(np.concatenate(logs), 0.5 * np.log(sum(len(x) for x in rows))))
    v = n * r / float(np.sum(r))
    return np.concatenate(rows), np.concatenate(rets), v, effective_number(v)


#: how a batch is drawn (option ``sampling``)
SAMPLINGS = ("independent", "mirrored")


def mirrored(eta: Array, sigma: Array, rng: np.random.Generator, n: int) -> Array:
    """``(n, L)`` draws in antithetic pairs η + σz, η − σz (the last one alone when n is odd):
    the pair's mean is η exactly, so the batch carries no sampling noise in η's direction."""
    half = rng.standard_normal(((n + 1) // 2, eta.size))
    z = np.concatenate((half, -half))[:n]
    out: Array = eta + sigma * z
    return out


#: the most iterations a search state keeps (each holds N θ of L parameters)
MAX_HISTORY = 50


@dataclass(frozen=True)
class ReuseOptions(EmOptions):
    """What every ``ephe-iw-*`` method takes."""

    history: int = opt.integer(
        f"H: the iterations reused beside the current batch, at most {MAX_HISTORY}",
        2,
        minimum=0,
    )
    min_kept: float = opt.number(
        "the weights' effective number 1/Σp² is raised to at least this (1: off)",
        8.0,
        minimum=1.0,
    )
    kl_bound: float | None = opt.number(
        "per-parameter KL bound of the step (nats); null: the full EM step",
        None,
        minimum=0.0,
        exclusive_minimum=True,
        nullable=True,
    )
    sigma_floor_ratio: float = opt.number(
        "σ never goes below this fraction of σ₀ (per parameter)",
        0.02,
        minimum=0.0,
        maximum=1.0,
    )
    sampling: str = opt.choice(
        "independent: Eq. 3's N independent draws; mirrored: pairs η ± σz (antithetic)",
        "independent",
        SAMPLINGS,
    )
    sigma_rate: float = opt.number(
        "c: σ² ← (1 − c)σ² + c·σ²_fit, a learning rate as CMA-ES's c_μ (1: Eq. 5's σ)",
        1.0,
        minimum=0.0,
        exclusive_minimum=True,
        maximum=1.0,
    )
    sigma_floor: float = opt.sigma_floor(EM_SIGMA_FLOOR)

    def finish(self, raw: Mapping[str, Any], n_per_iteration: int) -> Self:
        # the history lives in the search state, stored with every update: keep it bounded
        if self.history > MAX_HISTORY:
            raise ValueError(
                f"option 'history' must be an integer in 0..{MAX_HISTORY}, got {self.history}"
            )
        return self


def _k(*, nullable: bool) -> Any:
    text = "the number K of elites in batch units, default min(10, N)"
    if nullable:
        text += "; null: all samples"
    return opt.integer(text, default_n=opt.default_k, minimum=1, at_most_n=True, nullable=nullable)


def _k_sigma() -> Any:
    return opt.integer(
        "K_σ: the elites (batch units) whose weights fit σ about the new η; null: K's",
        None,
        minimum=1,
        at_most_n=True,
        nullable=True,
    )


@dataclass(frozen=True)
class ReuseKOptions(ReuseOptions):
    k: int = _k(nullable=False)
    k_sigma: int | None = _k_sigma()


@dataclass(frozen=True)
class ReuseFixedOptions(ReuseOptions):
    keep: int | None = opt.integer(
        "the baseline is the return with keep − 1 batch samples' mass above it, default "
        "max(2, N // 2); null: the default",
        default_n=lambda n: max(2, n // 2),
        minimum=2,
        at_most_n=True,
        nullable=True,
    )

    def finish(self, raw: Mapping[str, Any], n_per_iteration: int) -> Self:
        checked = super().finish(raw, n_per_iteration)
        return (
            checked
            if self.keep is not None
            else replace(checked, keep=max(2, n_per_iteration // 2))
        )


@dataclass(frozen=True)
class ReuseRwOptions(ReuseOptions):
    epsilon: float = opt.number(
        "the KL bound ε of the REPS dual", 0.1, minimum=0.0, exclusive_minimum=True
    )
    k: int | None = _k(nullable=True)


Opts = TypeVar("Opts", bound=ReuseOptions)


class Reuse(SeparableGaussian[Opts], Generic[Opts]):
    """The shared pooled update; subclasses set the weighting and its options."""

    weighting: str = ""
    requires_positive_returns: bool = False

    def initial_memory(self, options: Opts) -> dict[str, Any]:
        return {"history": []}

    def ask(self, state: SearchState, rng: np.random.Generator, n: int, options: Opts) -> Array:
        if options.sampling == "mirrored":
            return mirrored(state.eta, state.sigma, rng, n)
        return super().ask(state, rng, n, options)

    def weigh(self, pool: Pooled, options: Opts, n: int) -> tuple[Array, float | None, str | None]:
        """Weights over the pool (importance weights included), baseline, note."""
        k = int(getattr(options, "k", None) or n)
        keep = int(getattr(options, "keep", None) or max(2, n // 2))
        base = baseline_of(pool, self.weighting, 1.0, keep)
        if base is not None:
            # at least min_kept batch samples' mass above the baseline
            base = min(base, pool.rank_return(options.min_kept))
        return raw_weights(pool, self.weighting, k, base) * pool.v, base, None

    def sigma_weights(self, pool: Pooled, options: Opts, n: int, p: Array) -> Array:
        """The weights σ is fitted with: η's ``p``, or those of K_σ elites (``k_sigma``), so
        that the mean can follow a few elites while σ keeps the spread of more."""
        k_sigma = getattr(options, "k_sigma", None)
        if k_sigma is None or k_sigma == getattr(options, "k", None):
            return p
        weights, _, _ = self.weigh(pool, replace(options, **{"k": k_sigma}), n)
        return temper(weights, options.min_kept)[0]

    def tell(
        self, state: SearchState, thetas: Array, returns: Array, options: Opts
    ) -> tuple[SearchState, UpdateInfo]:
        theta_array, return_array = check_batch(
            state, thetas, returns, method=self.name, positive=self.requires_positive_returns
        )
        n = return_array.size
        pool_thetas, pool_returns, v, ess = importance_weights(state, theta_array, return_array)
        # every weighting is invariant to a positive scale of R: weigh R / max|R| so that
        # returns near the float range cannot overflow (the baseline is reported in R's units)
        scale = float(np.max(np.abs(pool_returns))) or 1.0
        pool = Pooled(pool_returns / scale, v)
        weights, baseline, note = self.weigh(pool, options, n)
        baseline = None if baseline is None else baseline * scale
        notes = [note] if note else []
        p, tau = temper(weights, options.min_kept)
        if tau < 1.0:
            notes.append(f"weights tempered (τ = {tau:.3g}) to keep {options.min_kept:g}")
        eta, sigma = state.eta, state.sigma
        if np.any(p > 0):
            p_sigma = self.sigma_weights(pool, options, n, p)
            eta, sigma = _step(state, pool_thetas, (p, p_sigma), options, notes)
        else:
            notes.append("no sample has weight; distribution kept")
        memory = _remember(state, theta_array, return_array, options.history, ess, v.size)
        late = _late_count(state)
        late_text = f" ({late} of them late results)" if late else ""
        notes.insert(0, f"reused {v.size - n} samples{late_text}, importance ESS {ess:.1f}")
        batch = p[:n]
        info = UpdateInfo(
            weights=batch,
            discarded=int(np.count_nonzero(batch == 0)),
            baseline=baseline,
            note="; ".join(notes),
        )
        return SearchState(eta, sigma, memory), info


def _step(
    state: SearchState,
    thetas: Array,
    weights: tuple[Array, Array],
    options: ReuseOptions,
    notes: list[str],
) -> tuple[Array, Array]:
    """Eq. 5's fit (η from the first weights, σ from the second about that η), smoothed by
    ``sigma_rate``, shortened by the KL bound, floored."""
    p, p_sigma = weights
    eta, sigma = weighted_fit(thetas, p)
    if p_sigma is not p:
        # Σ p_σ (θ − η')² = σ_σ² + (η_σ − η')²: the σ-weights' own spread about their mean
        # η_σ, plus that mean's distance from η' (hypot: no square overflows)
        eta_sigma, spread = weighted_fit(thetas, p_sigma)
        sigma = np.hypot(spread, eta_sigma - eta)
    if options.sigma_rate < 1.0:
        c = options.sigma_rate
        sigma = np.hypot(np.sqrt(1.0 - c) * state.sigma, np.sqrt(c) * sigma)
    if options.kl_bound is not None:
        eta, sigma, alpha = bounded_step(state.eta, state.sigma, eta, sigma, options.kl_bound)
        if alpha < 1.0:
            notes.append(f"step shortened to α = {alpha:.3g} by the KL bound")
    sigma0 = _sigma0(state)
    floor = np.maximum(options.sigma_floor, options.sigma_floor_ratio * sigma0)
    return eta, np.maximum(sigma, floor)


def _sigma0(state: SearchState) -> Array:
    """σ₀, kept in the memory from the first update on (the first state's σ is σ₀)."""
    return np.asarray(state.memory.get("sigma0", state.sigma), dtype=np.float64)


def with_late(state: SearchState, late: Sequence[Mapping[str, Any]]) -> SearchState:
    """``state`` with ``late`` (entries as the history's: eta, sigma, thetas, returns) to be
    pooled in the next ``tell`` only."""
    return SearchState(state.eta, state.sigma, {**dict(state.memory), "late": list(late)})


def _late_count(state: SearchState) -> int:
    """The late results :func:`importance_weights` pools (those of a distribution with σ > 0)."""
    if not np.all(state.sigma > 0):
        return 0
    late = state.memory.get("late", [])
    return sum(len(e["returns"]) for e in late if np.all(np.asarray(e["sigma"]) > 0))


def _remember(
    state: SearchState, thetas: Array, returns: Array, history: int, ess: float, pooled: int
) -> dict[str, Any]:
    """The memory after this update: the batch and the distribution it was drawn from."""
    entry = {
        "eta": state.eta.tolist(),
        "sigma": state.sigma.tolist(),
        "thetas": thetas.tolist(),
        "returns": returns.tolist(),
    }
    kept = [*state.memory.get("history", []), entry][-history:] if history > 0 else []
    memory = {key: value for key, value in state.memory.items() if key != "late"}
    return {
        **memory,
        "sigma0": _sigma0(state).tolist(),
        "history": kept,
        "last_update": {"importance_ess": ess, "pooled": pooled, "late": _late_count(state)},
    }


class EpheIwAbMean(Reuse[ReuseOptions]):
    """EPHE-AB-mean over the pool: the importance-weighted mean return as the baseline."""

    name = "ephe-iw-ab-mean"
    summary = (
        "EPHE-AB-mean with importance-weighted reuse of the last H iterations and collapse guards"
    )
    weighting = "ab-mean"
    options_type = ReuseOptions


class EpheIwFixed(Reuse[ReuseFixedOptions]):
    """The fixed baseline over the pool: the return with ``keep`` − 1 batch samples' mass above."""

    name = "ephe-iw-fixed"
    summary = "EPHE's fixed baseline with importance-weighted reuse of the last H iterations"
    weighting = "fixed"
    options_type = ReuseFixedOptions


class EpheIwK(Reuse[ReuseKOptions]):
    """EPHE-K over the pool: R on the best K batch samples' worth of mass."""

    name = "ephe-iw-k"
    summary = "EPHE-K with importance-weighted reuse of the last H iterations (R > 0)"
    weighting = "k"
    requires_positive_returns = True
    options_type = ReuseKOptions


class EpheIwCw(Reuse[ReuseKOptions]):
    """EPHE-CW over the pool: CMA-ES's rank weights with ranks in batch units."""

    name = "ephe-iw-cw"
    summary = "EPHE-CW with importance-weighted reuse of the last H iterations"
    weighting = "cw"
    options_type = ReuseKOptions


class EpheIwRw(Reuse[ReuseRwOptions]):
    """EPHE-RW over the pool: REPS weights on the importance-weighted elite distribution."""

    name = "ephe-iw-rw"
    summary = "EPHE-RW with importance-weighted reuse of the last H iterations"
    weighting = "rw"
    options_type = ReuseRwOptions

    def weigh(
        self, pool: Pooled, options: ReuseRwOptions, n: int
    ) -> tuple[Array, float | None, str | None]:
        p, temperature = reps_pooled(pool, options.k, options.epsilon)
        shown = "undetermined" if temperature is None else f"{temperature:.6g}"
        return p, None, f"REPS temperature η_T = {shown}"
