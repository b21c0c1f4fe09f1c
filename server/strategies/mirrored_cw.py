"""``ephe-cw-mirrored``: EPHE-CW on mirrored samples (ours, the lab's default).

EPHE-CW (CMA-ES's rank weights in Eq. 5) through the reuse methods' pool
(:mod:`server.strategies.reuse`) with three choices made for episodes, each measured in
docs/methods.md against the alternatives:

* ``sampling = "mirrored"``: the batch comes in antithetic pairs η ± σz (Brockhoff et al.
  2010's mirrored sampling). Each pair tells on which side of η a direction pays; the pairs'
  mean is η exactly, so the rank-weighted mean moves only where the returns differ.
* ``min_kept = 1``: no tempering. CW's weights already spread over the best K = 10 samples
  (an effective number 1/Σp² of 5.9 at N = 20), so σ never collapses onto one sample.
* ``k = N // 2``: CMA-ES's μ = λ/2 with λ = N, so the weights are CMA-ES's default
  recombination weights for a population of N at every batch size (EPHE-CW's K = 10 is that
  at the paper's N = 20 only; at N = 10 it keeps every sample, the worst included).
* the σ floor 0.02 σ₀ and, through the pool, late results; ``history`` (default
  :data:`HISTORY`) iterations reused by importance weights.

Every option of ``ephe-iw-cw`` is taken, with these defaults.
"""

from __future__ import annotations

from dataclasses import dataclass

from server.strategies import options as opt
from server.strategies.reuse import MAX_HISTORY, SAMPLINGS, Reuse, ReuseKOptions

#: the iterations reused by default
HISTORY = 0


def half_batch(n_per_iteration: int) -> int:
    """K = N // 2: CMA-ES's μ for λ = N (at least 1; N ≥ 2)."""
    return max(1, n_per_iteration // 2)


@dataclass(frozen=True)
class MirroredCwOptions(ReuseKOptions):
    """ReuseKOptions with the defaults of ``ephe-cw-mirrored``."""

    history: int = opt.integer(
        f"H: the iterations reused beside the current batch, at most {MAX_HISTORY}",
        HISTORY,
        minimum=0,
    )
    min_kept: float = opt.number(
        "the weights' effective number 1/Σp² is raised to at least this (1: off)",
        1.0,
        minimum=1.0,
    )
    sampling: str = opt.choice(
        "mirrored: pairs η ± σz (antithetic); independent: Eq. 3's N independent draws",
        "mirrored",
        SAMPLINGS,
    )
    k: int = opt.integer(
        "the number K of elites in batch units, default N // 2 (CMA-ES's μ for λ = N)",
        default_n=half_batch,
        minimum=1,
        at_most_n=True,
    )


class EpheCwMirrored(Reuse[MirroredCwOptions]):
    """EPHE-CW over mirrored samples, late results pooled."""

    name = "ephe-cw-mirrored"
    summary = (
        "EPHE-CW on mirrored (antithetic) samples with a σ floor and late results reused "
        "(ours, the default)"
    )
    weighting = "cw"
    options_type = MirroredCwOptions
