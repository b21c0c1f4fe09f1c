"""A kept comparison cell is served only while it is what running it now would give.

Its key holds the resolved options (the strategy's defaults after parsing) and a hash of the
source of the modules it runs (bench.compare.cache_key); a cell kept under older code or other
defaults misses.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import pytest

from bench.compare import cache_key
from bench.compare.plan import ALL_LINES, TASKS
from bench.compare.run import Job, cache_path
from server.strategies import get_strategy


def test_the_key_holds_the_options_as_resolved_not_as_written() -> None:
    task = TASKS["balancer-hw"]  # N = 10: the default k = N // 2 = 5
    line = ALL_LINES["ephe-cw-mirrored"]
    written = replace(line, options={"k": 5, "sampling": "mirrored"})
    other = replace(line, options={"k": 4})
    key = cache_key.cell_key(task.task_id, line, task.overrides)
    assert key["options"]["k"] == 5 and key["options"]["history"] == 0
    assert key["body"]["n_per_iteration"] == 10
    digest = cache_key.cell_digest(task.task_id, line, task.overrides)
    assert cache_key.cell_digest(task.task_id, written, task.overrides) == digest
    assert cache_key.cell_digest(task.task_id, other, task.overrides) != digest


def test_a_changed_default_is_a_new_key(monkeypatch: pytest.MonkeyPatch) -> None:
    """The line names no k: only its default resolves it, and a new default misses."""
    job = Job("cartpole", "ephe-cw-mirrored", 20, 300, 1)
    before = cache_path(Path("/kept"), job)
    assert cache_path(Path("/kept"), job) == before
    monkeypatch.setattr(cache_key, "get_strategy", lambda name: _Resolving(name, {"k": 5}))
    after = cache_path(Path("/kept"), job)
    assert after != before and after.parent == before.parent
    assert after.name.startswith("cartpole_ephe-cw-mirrored_r20_b300_s1_")


class _Resolving:
    """A strategy whose parsing resolves one option differently (a changed default)."""

    def __init__(self, name: str, changed: dict[str, object]) -> None:
        self._strategy = get_strategy(name)
        self._changed = changed

    def parse_options(self, raw: object, n: int, dim: int) -> object:
        return replace(self._strategy.parse_options(raw, n, dim), **self._changed)


def _package(root: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_the_source_digest_follows_imports_and_misses_on_any_change(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _package(
        tmp_path,
        {
            "cellpkg/__init__.py": "from cellpkg.registry import ALL\n",
            "cellpkg/registry.py": "import cellpkg.other\nALL = 1\n",
            "cellpkg/task.py": "from cellpkg.physics import step\nimport json\n",
            "cellpkg/physics.py": "from cellpkg import shared\ndef step(x): return x @ x\n",
            "cellpkg/shared.py": "Q = 1.0\n",
            "cellpkg/other.py": "X = 1\n",
        },
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(cache_key, "SOURCE_PACKAGES", ("cellpkg.",))

    def digest() -> str:
        cache_key.source_digest.cache_clear()
        for name in [m for m in sys.modules if m.startswith("cellpkg")]:
            del sys.modules[name]
        return cache_key.source_digest(("cellpkg.task",))

    first = digest()
    assert digest() == first
    # a module imported by name from its package is followed; the package's __init__ and
    # what only it imports are not
    (tmp_path / "cellpkg/other.py").write_text("X = 2\n")
    (tmp_path / "cellpkg/registry.py").write_text("ALL = 2\n")
    assert digest() == first
    (tmp_path / "cellpkg/shared.py").write_text("Q = 2.0\n")
    second = digest()
    assert second != first
    (tmp_path / "cellpkg/physics.py").write_text(
        "from cellpkg import shared\ndef step(x): return x * x\n"
    )
    assert digest() not in (first, second)
    cache_key.source_digest.cache_clear()


def test_a_cell_runs_the_task_and_strategy_modules_and_the_evaluation(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    modules = cache_key.cell_modules("balancer", "ephe-cw-mirrored")
    assert "agent.tasks.balancer" in modules and "server.strategies.mirrored_cw" in modules
    assert set(cache_key.EVALUATION_MODULES) <= set(modules)
    job = Job("balancer", "ephe-cw-mirrored", 20, 100, 1)
    kept = cache_path(Path("/kept"), job)
    monkeypatch.setattr(cache_key, "source_digest", lambda roots: "older code")
    assert cache_path(Path("/kept"), job) != kept
