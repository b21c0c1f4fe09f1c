"""The container set-up, checked without a Docker engine: every command a service runs is a
real entry point with real flags, and the image installs the way the README does."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from typing import Any

import pytest
import yaml

from tests.servers import ROOT

SCRIPTS: dict[str, str] = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]


def substitute(text: str) -> str:
    """Compose's ${VAR:-default} and ${VAR:?message} with the defaults a fresh shell gets."""
    text = re.sub(r"\$\{[A-Z_]+:-([^}]*)\}", r"\1", text)
    return re.sub(r"\$\{[A-Z_]+:\?[^}]*\}", "secret", text)


def compose() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load(substitute((ROOT / "docker/compose.yaml").read_text()))
    return data


def k8s_commands() -> list[list[str]]:
    commands = []
    for path in sorted((ROOT / "docker/k8s").glob("*.yaml")):
        for doc in yaml.safe_load_all(path.read_text()):
            spec = doc.get("spec", {})
            pod = spec.get("template", {}).get("spec", {})
            commands += [c["command"] for c in pod.get("containers", [])]
    return commands


def help_text(command: list[str]) -> str:
    """The --help of the entry point (and subcommand) that ``command`` runs."""
    module, _, func = SCRIPTS[command[0]].partition(":")
    sub = [command[1]] if len(command) > 1 and not command[1].startswith("-") else []
    code = f"import sys; from {module} import {func}; sys.exit({func}({[*sub, '--help']!r}))"
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def all_commands() -> list[list[str]]:
    services = compose()["services"]
    return [s["command"] for s in services.values() if "command" in s] + k8s_commands()


@pytest.mark.parametrize("command", all_commands(), ids=lambda c: " ".join(c[:2]))
def test_every_command_is_an_entry_point_with_real_flags(command: list[str]) -> None:
    assert command[0] in SCRIPTS, f"{command[0]} is not a console script of ephe-lab"
    text = help_text(command)
    for flag in (a for a in command if a.startswith("--")):
        assert re.search(rf"(^|\s|\[){re.escape(flag)}(\s|=|,|\]|$)", text, re.M), (
            f"{' '.join(command[:2])} has no flag {flag}"
        )


def test_compose_services_and_their_wiring() -> None:
    services = compose()["services"]
    assert {"server", "worker", "dashboard"} <= set(services)
    server = services["server"]
    assert any(v.endswith(":/data") for v in server["volumes"])
    assert "ephe-data" in compose()["volumes"]
    assert "healthz" in " ".join(server["healthcheck"]["test"])
    for name in ("worker", "dashboard", "setup"):
        assert "http://server:8000" in services[name]["command"]
    for s in services.values():
        assert s["environment"]["EPHE_TOKEN"] == "secret"  # taken from the environment
        for port in s.get("ports", []):
            assert port.startswith("127.0.0.1:")


def test_the_image_installs_the_wheel_with_the_labs_extras() -> None:
    """Non-editable: the wheel is built in a stage of its own and installed with the extras
    the README's scripts/lab installs; no editable link into a source tree."""
    dockerfile = (ROOT / "docker/Dockerfile").read_text()
    lab = (ROOT / "scripts/lab").read_text()
    extras = re.search(r"source scripts/venv.sh ([a-z,]+)", lab)
    assert extras is not None
    assert "pip wheel --quiet --no-deps --wheel-dir /wheels ." in dockerfile
    assert f'pip install --quiet "${{wheel}}[{extras.group(1)}]"' in dockerfile
    assert not re.search(r"pip install[^\n]* -e ", dockerfile)
    assert "python -m venv" in dockerfile
    assert re.search(r"^USER lab$", dockerfile, re.M)
    readme = (ROOT / "README.md").read_text()
    assert "scripts/lab" in readme and "scripts/test" in readme
    assert (ROOT / ".ci/run").read_text().strip().endswith("exec scripts/test")


def test_the_image_holds_every_package_the_wheel_installs() -> None:
    """A package left out of the image's COPY lines would fail at the first import there."""
    include = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "packages"
    ]["find"]["include"]
    packages = {p.rstrip("*") for p in include}
    dockerfile = (ROOT / "docker" / "Dockerfile").read_text()
    copied = set(re.findall(r"^COPY (\w+) \./\1$", dockerfile, re.M))
    assert packages <= copied, f"not copied into the image: {sorted(packages - copied)}"


def test_the_build_context_leaves_out_the_venv_git_and_databases() -> None:
    """The context is the repository root: without .dockerignore the virtual environment, the
    history and a lab's SQLite files (with their WAL) would be sent to the builder."""
    patterns = {
        line.strip()
        for line in (ROOT / ".dockerignore").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    }
    assert {".git", ".venv", "*.sqlite3", "*.sqlite3-wal", "*.sqlite3-shm"} <= patterns


def k8s_images() -> list[dict[str, Any]]:
    containers = []
    for path in sorted((ROOT / "docker/k8s").glob("*.yaml")):
        for doc in yaml.safe_load_all(path.read_text()):
            pod = doc.get("spec", {}).get("template", {}).get("spec", {})
            containers += pod.get("containers", [])
    return containers


def test_the_cluster_pulls_a_released_image_from_a_registry() -> None:
    """``ephe-lab:latest`` exists only on the machine that built it: a cluster's nodes pull a
    registry's image, tagged with the project's version (what --version and /api/info say)."""
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    containers = k8s_images()
    assert len(containers) == 3
    for c in containers:
        registry, _, rest = c["image"].partition("/")
        assert "." in registry, f"{c['image']} names no registry"
        assert rest.endswith(f"/ephe-lab:{version}"), c["image"]
        assert c["imagePullPolicy"] == "IfNotPresent"
    readme = (ROOT / "docker/k8s/README.md").read_text()
    assert "docker push" in readme and containers[0]["image"].rsplit(":", 1)[0] in readme


def test_the_docs_warn_against_sqlite_on_a_network_file_system() -> None:
    for page in ("docs/operations.md", "docker/k8s/README.md"):
        text = (ROOT / page).read_text()
        for name in ("NFS", "SMB", "EFS"):
            assert name in text, f"{page} does not warn against {name}"
