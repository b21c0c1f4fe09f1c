"""A program whose extra is not installed says which to install, instead of a traceback.

The console scripts import only the standard library and :mod:`ephe` at the top; what an extra
brings (FastAPI, numpy, viser, ...) is imported when the command runs, inside
:func:`needs_extra`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from ephe.contract.exits import EXIT_FAILED

#: the project's own top-level packages: a missing one is a broken install, not a missing extra
OWN = frozenset({"ephe", "server", "agent", "web"})


def needs_extra(program: str, extra: str, run: Callable[[], int]) -> int:
    """``run()``, or :data:`EXIT_FAILED` with one line naming the extra to install."""
    try:
        return run()
    except ModuleNotFoundError as e:
        missing = (e.name or "").split(".")[0]
        if not missing or missing in OWN:
            raise
        print(
            f"{program}: the module {missing!r} is not installed; {program} needs the "
            f"'{extra}' extra: pip install 'ephe-lab[{extra}]'",
            file=sys.stderr,
        )
        return EXIT_FAILED
