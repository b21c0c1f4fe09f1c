"""The import rules: agent/ never imports server/ or web/; server/ never agent/ or web/;
web/ neither. Agents run on phones and small boards with only the `agent` extra installed.
ephe.contract and ephe.subprocesses take only the standard library, ephe.client only them
and httpx; the server
never uses the client (it is the other end)."""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.servers import ROOT

FORBIDDEN = {
    "agent": {"server", "web"},
    "server": {"agent", "web"},
    "web": {"agent", "server"},
    "ephe": {"agent", "server", "web", "bench"},
}


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def imported_roots(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    roots: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            roots.add(node.module.split(".")[0])
    return roots


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_packages_keep_to_their_side(package: str) -> None:
    files = sorted((ROOT / package).rglob("*.py"))
    if package != "web":
        assert files, f"{package}/ has no modules"
    offenders = {
        str(f.relative_to(ROOT)): sorted(imported_roots(f) & FORBIDDEN[package]) for f in files
    }
    assert {f: bad for f, bad in offenders.items() if bad} == {}


def test_the_agent_runs_without_the_server_dependencies() -> None:
    """With FastAPI, SciPy and pycma made unimportable, every agent module still imports."""
    modules = sorted(
        ".".join(p.relative_to(ROOT).with_suffix("").parts)
        for p in (ROOT / "agent").rglob("*.py")
        if p.name != "__main__.py"
    )
    code = (
        "import sys\n"
        "for blocked in ('fastapi', 'scipy', 'cma', 'cmaes', 'uvicorn', 'starlette', 'viser'):\n"
        "    sys.modules[blocked] = None\n"
        f"import importlib\nfor m in {modules!r}:\n    importlib.import_module(m)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stderr


STDLIB = set(sys.stdlib_module_names) | {"__future__"}


def foreign_imports(folder: str, allowed: Callable[[str], bool]) -> dict[str, list[str]]:
    """Per module of ``folder`` (which must have some), the imports ``allowed`` refuses."""
    files = sorted((ROOT / folder).rglob("*.py"))
    assert files, f"{folder}/ has no modules"
    offenders = {
        str(f.relative_to(ROOT)): sorted(m for m in imported_modules(f) if not allowed(m))
        for f in files
    }
    return {f: bad for f, bad in offenders.items() if bad}


def test_the_contract_takes_only_the_standard_library() -> None:
    def allowed(m: str) -> bool:
        return m.split(".", maxsplit=1)[0] in STDLIB or m.startswith("ephe.contract")

    assert foreign_imports("ephe/contract", allowed) == {}


def test_the_client_takes_only_the_contract_and_httpx() -> None:
    def allowed(m: str) -> bool:
        return m.split(".", maxsplit=1)[0] in {*STDLIB, "httpx"} or m.startswith(
            ("ephe.contract", "ephe.client", "ephe.subprocesses")
        )

    # pandas is the optional extra [frames] of the one module that makes DataFrames
    assert foreign_imports("ephe/client", allowed) == {"ephe/client/frame.py": ["pandas"]}


def test_the_process_helper_takes_only_the_standard_library() -> None:
    imported = imported_modules(ROOT / "ephe" / "subprocesses.py")
    assert imported and all(m.split(".", maxsplit=1)[0] in STDLIB for m in imported), imported


def test_the_command_line_kit_takes_only_the_standard_library() -> None:
    """``ephe.cli`` runs before an extra is known to be installed: it must import without one."""

    def allowed(m: str) -> bool:
        return m.split(".", maxsplit=1)[0] in STDLIB or m.startswith(("ephe.contract", "ephe.cli"))

    assert foreign_imports("ephe/cli", allowed) == {}


def test_the_server_never_uses_the_client() -> None:
    assert foreign_imports("server", lambda m: not m.startswith("ephe.client")) == {}
