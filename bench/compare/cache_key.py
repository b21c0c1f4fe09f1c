"""What a kept comparison cell is keyed on: everything that decides its runs.

A cell (task, method) is kept in ``--cache`` and served again instead of being rerun. It may be
served only while it is what running it now would give, so its key holds, beside the job's
runs, budget and seed:

* the experiment body the lockstep would post (method, η₀, σ₀, N, the protocol's overrides);
* the method's options as the strategy resolves them (:meth:`Strategy.parse_options`: every
  default filled in), so a changed default is a new key even where the line names no option;
* a hash of the source of the strategy's and the task's modules and of every project module
  they import, so a cell run under older physics or an older update simply misses.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import json
from collections.abc import Iterable, Mapping
from functools import cache
from pathlib import Path
from typing import Any

from agent.tasks import get_task
from bench.reproduce.figures import Line
from bench.reproduce.lockstep import experiment_body
from server.strategies import get_strategy

#: the packages whose modules decide a run's numbers: the tasks, the agent's evaluation
#: (multi-start plans, seeding) and the strategies
SOURCE_PACKAGES = ("agent.", "server.strategies.")
#: the modules every evaluation goes through, whatever the task
EVALUATION_MODULES = ("agent.tasks.base", "agent.multistart", "agent.seeding")


def _module_file(name: str) -> Path | None:
    """The source file of module ``name``; None for a package's ``__init__`` or a non-module.

    A package's ``__init__`` is not followed: ``from agent.tasks import get_task`` would pull
    in every task through the registry, and a cell depends on the modules it runs only.
    """
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    if spec is None or spec.origin is None or spec.submodule_search_locations is not None:
        return None
    return Path(spec.origin) if spec.origin.endswith(".py") else None


def _imported(tree: ast.Module) -> Iterable[str]:
    """The absolute module names an import statement of ``tree`` may name."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module
            yield from (f"{node.module}.{alias.name}" for alias in node.names)


@cache
def source_digest(roots: tuple[str, ...]) -> str:
    """SHA-256 over the source of ``roots`` and every project module they import, in name
    order (read once per process)."""
    seen: dict[str, Path] = {}
    todo = list(roots)
    while todo:
        name = todo.pop()
        if name in seen or not name.startswith(SOURCE_PACKAGES):
            continue
        path = _module_file(name)
        if path is None:
            continue
        seen[name] = path
        todo.extend(_imported(ast.parse(path.read_bytes())))
    digest = hashlib.sha256()
    for name in sorted(seen):
        digest.update(f"{name}\n".encode())
        digest.update(seen[name].read_bytes())
    return digest.hexdigest()


def cell_modules(task_id: str, method: str) -> tuple[str, ...]:
    """The modules a cell runs: the strategy's, the task's model and policy, the evaluation."""
    task = get_task(task_id)
    strategy = type(get_strategy(method)).__module__
    physics = (type(task.model).__module__, type(task.policy).__module__)
    return tuple(sorted({strategy, *physics, *EVALUATION_MODULES}))


def cell_key(task_id: str, line: Line, overrides: Mapping[str, Any]) -> dict[str, Any]:
    """What decides a cell's runs beside its runs, budget and seed, as JSON data."""
    task = get_task(task_id)
    body: dict[str, Any] = dict(
        experiment_body(task, line, seed=0, iterations=1, name="", overrides=overrides)
    )
    options = get_strategy(line.method).parse_options(
        body.pop("options"), int(body["n_per_iteration"]), len(body["eta0"])
    )
    for varying in ("seed", "max_iterations", "name"):
        body.pop(varying, None)
    return {
        "body": body,
        "options": options.to_json(),
        "source": source_digest(cell_modules(task_id, line.method)),
    }


def cell_digest(task_id: str, line: Line, overrides: Mapping[str, Any]) -> str:
    """SHA-256 of :func:`cell_key`."""
    text = json.dumps(cell_key(task_id, line, overrides), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()
