"""The update methods an experiment may name in its ``"method"`` field: the one list of them.

Everything else that knows the methods reads it: ``METHODS`` (the names), the ``Method`` type
of the HTTP schema, ``GET /api/methods`` (names, summaries, option schemas and defaults).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal

from server.strategies.base import Strategy
from server.strategies.cma_es import CmaEs
from server.strategies.ephe import (
    Ephe,
    EpheAbMean,
    EpheAbSd,
    EpheCw,
    EpheFixed,
    EpheK,
    EpheRw,
)
from server.strategies.fem import Fem
from server.strategies.mirrored_cw import EpheCwMirrored
from server.strategies.nes import Nes, Snes
from server.strategies.pgpe import Pgpe
from server.strategies.reuse import EpheIwAbMean, EpheIwCw, EpheIwFixed, EpheIwK, EpheIwRw
from server.strategies.sys_pgpe import SysPgpe

#: The methods, named in the API exactly as in the paper's comparisons, in the order they are
#: listed to users; then the paper's EM weightings with importance-weighted reuse; then ours.
STRATEGIES: tuple[type[Strategy[Any]], ...] = (
    Ephe,
    EpheK,
    EpheFixed,
    EpheAbMean,
    EpheAbSd,
    EpheCw,
    EpheRw,
    Pgpe,
    Nes,
    SysPgpe,
    Snes,
    Fem,
    CmaEs,
    EpheIwAbMean,
    EpheIwK,
    EpheIwFixed,
    EpheIwCw,
    EpheIwRw,
    EpheCwMirrored,
)
METHODS: tuple[str, ...] = tuple(strategy.name for strategy in STRATEGIES)
_BY_NAME = dict(zip(METHODS, STRATEGIES, strict=True))

if TYPE_CHECKING:
    Method = str
else:
    # the HTTP schema's enum of method names, read from the tuple above
    Method = Literal[METHODS]


def get_strategy(name: str) -> Strategy[Any]:
    """The strategy called ``name``; ``KeyError`` naming the known methods otherwise."""
    try:
        factory = _BY_NAME[name]
    except (KeyError, TypeError):
        raise KeyError(f"unknown method {name!r}; known methods: {', '.join(METHODS)}") from None
    return factory()
