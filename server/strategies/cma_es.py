"""CMA-ES (Hansen and Ostermeier 2001) through ``cmaes``, with its state as plain arrays.

``cmaes`` is the small numpy CMA-ES that Optuna's CMA sampler is built on. Its whole search
state is a few arrays, so this method keeps exactly those in the state's memory and nothing
else: the step size σ, the evolution paths p_σ and p_c, the generation, and the eigen
decomposition C = B diag(D²) Bᵀ of the covariance (B packed as base64 float64, see
:mod:`server.strategies.packed`). The mean is the state's η. The size of the state and the
cost of an update do not grow with the iteration count, and no pickle is stored.

Set-up: mean = η₀, step size 1, covariance diag(σ₀²) (so the initial per-parameter SD is σ₀
exactly), population size λ = N. The reported σ is the marginal SD σ_step·sqrt(diag C).

Equal to the library's own loop. ``tell`` rebuilds a ``cmaes.CMA`` from the stored arrays and
calls the library's own ``tell``; B and D are what the library computes at the start of its
next ``ask``, and C is rebuilt from them with the library's own expression. ``ask`` computes
the library's sample θ = m + σ_step·B D z per sample with the same operations (``B * D``
formed once instead of ``B.dot(np.diag(D))`` per sample: the same matrix to the bit, L³ less
work each). So the numbers equal, bit for bit, an uninterrupted ``cmaes`` loop fed the same
normal draws (tested). Samples are drawn only from the generator passed to ``ask``.

``tell`` gives the library −R (it minimizes); rows clipped to the experiment's bounds after
asking enter as given. The update report: weights = the positive recombination weights by rank
(the mean update's weights), discarded = N − μ, baseline None. ``sigma_floor`` (default 0)
rescales a coordinate of C whose SD would fall below it. The library refuses parameters of
magnitude 10³² or more: η₀, σ₀ that could draw such θ are refused at creation, and a
run that grows its distribution to them is refused at ``tell``.

A state written by the earlier pycma-based version of this method (``memory["pycma"]``) is
converted when read (:mod:`server.strategies.cma_legacy`).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from server.strategies import cma_legacy, packed
from server.strategies import options as opt
from server.strategies.base import (
    SAMPLE_REACH,
    Array,
    SearchState,
    UpdateInfo,
    check_batch,
    check_init,
)

if TYPE_CHECKING:
    from cmaes import CMA


def _cma() -> type[CMA]:
    """``cmaes.CMA``, imported at its first use: the package imports scipy.stats, seconds of a
    server's start-up that a lab without a CMA-ES experiment never needs."""
    import cmaes

    library: type[CMA] = cmaes.CMA
    return library


#: what ``cmaes`` accepts: |mean| and every |θ| below 10³², the step size at most 10³²
LIBRARY_LIMIT = 1e32


@dataclass(frozen=True)
class CmaOptions(opt.MethodOptions):
    popsize: int = opt.integer(
        "λ, the number of samples per iteration: must equal N",
        default_n=lambda n: n,
        minimum=1,
    )
    sigma_floor: float = opt.sigma_floor(0.0)

    # CMA-ES's weights need μ = ⌊λ/2⌋ ≥ 1 positive and at least one negative weight
    minimum_n = 3

    def finish(self, raw: Mapping[str, Any], n_per_iteration: int) -> CmaOptions:
        if self.popsize != n_per_iteration:
            raise ValueError(
                f"option 'popsize' is the number of samples per iteration and must equal "
                f"n_per_iteration ({n_per_iteration}), got {opt.show(raw.get('popsize'))}"
            )
        return self


class _NoGenerator:
    def randn(self, *shape: int) -> Array:
        raise RuntimeError("CMA-ES sampled outside Strategy.ask (no generator was routed)")


def _memory(es: CMA) -> dict[str, Any]:
    b, d = es._eigen_decomposition()  # what the library's next ask computes first
    return {
        "format": cma_legacy.FORMAT,
        "generation": int(es._g),
        "step_size": float(es._sigma),
        "p_sigma": es._p_sigma.tolist(),
        "p_c": es._pc.tolist(),
        "eigenvectors": packed.pack(b),
        "eigenvalues_sqrt": d.tolist(),
    }


def _state(es: CMA, sigma_floor: float) -> SearchState:
    b, d = es._eigen_decomposition()
    sigma = es._sigma * np.sqrt((b**2) @ (d**2))  # σ_step·sqrt(diag C), C = B D² Bᵀ
    # C was rescaled to the floor before its decomposition; max() makes the report exact
    return SearchState(es._mean.copy(), np.maximum(sigma, sigma_floor), _memory(es))


def _new(mean: Array, step_size: float, popsize: int, cov: Array | None = None) -> CMA:
    # with λ = 3, μ_eff = 1 and the rank-μ rate is 0: the library divides by it once, for a
    # bound that min() then discards
    with np.errstate(divide="ignore"):
        return _cma()(mean=mean, sigma=step_size, population_size=popsize, cov=cov)


@functools.lru_cache(maxsize=32)
def _constants(dim: int, popsize: int) -> CMA:
    """The library's object for (L, λ) as its constructor leaves it: its learning rates and
    weights depend on L and λ only, and building them costs more than a generation at L = 7.
    Never handed out: :func:`_library` copies it."""
    return _new(np.zeros(dim), 1.0, popsize)


def _draw(state: SearchState, rng: np.random.Generator, n: int) -> Array:
    """The library's ``ask`` n times: θ = m + σ_step·B D z, z ~ N(0, I) drawn per sample.

    The library forms ``B.dot(np.diag(D))`` for every sample (L³ operations each); ``B * D`` is
    the same matrix to the bit (each entry is one product plus exact zeros), formed once.
    """
    b, d = _decomposition(state)
    bd = b * d
    mean, step = state.eta, float(state.memory["step_size"])
    rows = [mean + step * bd.dot(rng.standard_normal(state.dim)) for _ in range(n)]
    return np.array(rows, dtype=np.float64).reshape(n, state.dim)


def _decomposition(state: SearchState) -> tuple[Array, Array]:
    b = packed.unpack(state.memory["eigenvectors"], (state.dim, state.dim))
    return b, np.asarray(state.memory["eigenvalues_sqrt"], dtype=np.float64)


def _library(state: SearchState, popsize: int) -> CMA:
    """The library's object at ``state``, as its ``tell`` finds it after its own ``ask``."""
    memory = state.memory
    es: CMA = object.__new__(_cma())  # not copy.copy: its pickling packs C
    es.__dict__.update(vars(_constants(state.dim, popsize)))
    es._funhist_values = es._funhist_values.copy()  # tell writes into it
    es._mean = state.eta.copy()  # tell adds to it in place
    es._sigma = float(memory["step_size"])
    b, d = _decomposition(state)
    es._B, es._D = b, d
    # the library's np.dot(np.dot(B, np.diag(D**2)), B.T), without its L³ product by a
    # diagonal matrix (B * D² is that product to the bit)
    es._C = np.dot(b * d**2, b.T)
    es._p_sigma = np.asarray(memory["p_sigma"], dtype=np.float64)
    es._pc = np.asarray(memory["p_c"], dtype=np.float64)
    es._g = int(memory["generation"])
    es._rng = _NoGenerator()
    return es


def _floored(es: CMA, sigma_floor: float) -> None:
    """Rescale the coordinates of C whose marginal SD fell below ``sigma_floor``."""
    if sigma_floor <= 0:
        return
    sd = es._sigma * np.sqrt(np.diag(es._C))
    scale = np.where(sd < sigma_floor, sigma_floor / np.maximum(sd, 1e-300), 1.0)
    if np.any(scale != 1.0):
        es._C = es._C * np.outer(scale, scale)
        es._B, es._D = None, None


class CmaEs:
    name = "cma-es"
    summary = "CMA-ES (Hansen and Ostermeier 2001) through cmaes, full covariance"
    requires_positive_returns = False
    options_type = CmaOptions

    def parse_options(self, raw: Any, n_per_iteration: int, dim: int) -> CmaOptions:
        return CmaOptions.parse(raw, n_per_iteration, dim, self.name)

    def init(
        self, eta0: Array, sigma0: Array, options: CmaOptions, rng: np.random.Generator
    ) -> SearchState:
        eta, sigma = check_init(eta0, sigma0, options.sigma_floor)
        if np.any(sigma == 0):
            raise ValueError("CMA-ES needs every sigma0 > 0 (its covariance starts at σ₀²)")
        if np.any(np.abs(eta) + SAMPLE_REACH * sigma >= LIBRARY_LIMIT):
            raise ValueError(
                f"CMA-ES needs every |eta0| + {SAMPLE_REACH:g}·sigma0 < {LIBRARY_LIMIT:g} "
                "(the library's bound on θ); rescale the parameters"
            )
        es = _new(eta, 1.0, options.popsize, np.diag(sigma**2))
        return _state(es, options.sigma_floor)

    def ask(
        self, state: SearchState, rng: np.random.Generator, n: int, options: CmaOptions
    ) -> Array:
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"n must be a positive integer, got {n!r}")
        state, _ = cma_legacy.current(state)
        return _draw(state, rng, int(n))

    def tell(
        self, state: SearchState, thetas: Array, returns: Array, options: CmaOptions
    ) -> tuple[SearchState, UpdateInfo]:
        theta_array, return_array = check_batch(
            state, thetas, returns, method=self.name, positive=False
        )
        if np.any(np.abs(theta_array) >= LIBRARY_LIMIT):
            raise ValueError(f"CMA-ES needs every |θ| < {LIBRARY_LIMIT:g}")
        state, note = cma_legacy.current(state)
        es = _library(state, options.popsize)
        # the library minimizes, and uses the values only to rank them
        es.tell([(x, -float(r)) for x, r in zip(theta_array, return_array, strict=True)])
        _floored(es, options.sigma_floor)
        order = np.argsort(-return_array, kind="stable")  # the library's stable sort
        weights = np.zeros(return_array.size)
        weights[order[: es._mu]] = es._weights[: es._mu]
        info = UpdateInfo(weights, return_array.size - int(es._mu), None, note)
        return _state(es, options.sigma_floor), info
