"""What a user installs: the wheel's packages, and an entry point whose extra is missing."""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from ephe.contract.exits import EXIT_FAILED
from tests.servers import ROOT

PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
#: what the wheel may install at the top level: the three programs and the shared package
INSTALLED = {"agent", "ephe", "server", "web"}


@pytest.mark.slow
def test_the_wheel_installs_the_programs_not_the_benchmarks_or_tests(tmp_path: Path) -> None:
    # A copy, so the build's own files (build/, *.egg-info) stay out of the clone.
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    for folder in (*INSTALLED, "bench", "tests"):
        shutil.copytree(ROOT / folder, src / folder, ignore=shutil.ignore_patterns("__pycache__"))
    build = ["wheel", "--quiet", "--no-deps", "--no-build-isolation"]
    done = subprocess.run(
        [sys.executable, "-m", "pip", *build, "--wheel-dir", str(tmp_path / "out"), str(src)],
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    (wheel,) = (tmp_path / "out").glob("ephe_lab-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert top == INSTALLED
    assert "server/cli.py" in names and "ephe/cli/options.py" in names


#: per console script: its extra, a module of that extra made unimportable, and a command
MISSING = {
    "ephe-server": ("server", "fastapi", ["--port", "1"]),
    "ephe-agent": ("agent", "numpy", ["sim", "--experiment", "1"]),
    "ephe-dashboard": ("web", "viser", []),
}


@pytest.mark.parametrize("program", sorted(PROJECT["scripts"]))
def test_an_entry_point_without_its_extra_names_the_extra(program: str) -> None:
    extra, blocked, argv = MISSING[program]
    module, _, function = PROJECT["scripts"][program].partition(":")
    code = (
        f"import sys\nsys.modules[{blocked!r}] = None\n"
        f"from {module} import {function}\nsys.exit({function}({argv!r}))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == EXIT_FAILED, done.stderr
    assert "Traceback" not in done.stderr
    assert f"pip install 'ephe-lab[{extra}]'" in done.stderr
    assert f"{blocked!r} is not installed" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
