"""Every shell command block of the README and the docs is run here, or says why it is not.

A command block is a fenced block tagged ``sh``, ``bash``, ``shell`` or ``console`` (in a
``console`` block only the ``$ `` lines and their continuations are commands; the rest is their
output), or an untagged block whose first line starts with a command (``ephe-server``,
``python``, ``pip``, ...). Each one is run with bash (``set -euo pipefail``), in order, in a
scratch directory that links the repository's top-level files (so ``docs/examples/...``
resolves and nothing is written into the clone), with

* a learner server of its own per page, on loopback at a free port, its store the scratch
  directory's ``ephe.sqlite3``; the docs' address ``http://127.0.0.1:8000`` is rewritten to it,
  and ``EPHE_SERVER`` and ``EPHE_DB`` name it;
* ``ephe-server``, ``ephe-agent``, ``ephe-dashboard`` and ``python`` running this clone's code;
* ``WORK``, the scratch directory; a timeout of :data:`BLOCK_TIMEOUT` seconds each.

A block that cannot run here (it needs a robot, a phone, docker, kubectl, a browser, minutes,
or it holds placeholders such as ``EPHE_TOKEN=...``) carries a marker on the line just before
its fence, which this test reads::

    <!-- not run: needs a phone -->

So a new block is either run by this test or excused in the doc, in words a reader sees too.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from server.settings import Settings
from tests.servers import ROOT, ThreadServer

PAGES = sorted(
    [ROOT / "README.md", *(ROOT / "docs").rglob("*.md"), *(ROOT / "docker").rglob("*.md")]
)
SHELL = {"sh", "bash", "shell", "console"}
#: an untagged block starting with one of these is a command block too
COMMAND_WORDS = (
    "ephe-server",
    "ephe-agent",
    "ephe-dashboard",
    "python",
    ".venv/",
    "pip",
    "curl",
    "scripts/",
    "docker",
    "kubectl",
)
MARKER = re.compile(r"^\s*<!-- not run: (?P<reason>[^>]*\S)\s*-->\s*$")
FENCE = re.compile(r"^(?P<indent>\s*)```(?P<info>[\w-]*)\s*$")
BLOCK_TIMEOUT = 30.0
DOCS_ADDRESS = "http://127.0.0.1:8000"
PROGRAMS = {"ephe-server": "server", "ephe-agent": "agent", "ephe-dashboard": "web"}


@dataclass(frozen=True)
class Block:
    page: Path
    line: int  # of the opening fence, 1-based
    info: str
    text: str
    excuse: str | None  # the marker's reason, None: to be run

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"

    def is_command(self) -> bool:
        if self.info in SHELL:
            return True
        first = next((ln.strip() for ln in self.text.splitlines() if ln.strip()), "")
        return self.info == "" and first.startswith(COMMAND_WORDS)

    def script(self) -> str:
        """The commands, without a console block's prompts and output."""
        if self.info != "console":
            return self.text
        commands: list[str] = []
        current: list[str] | None = None
        for raw in self.text.splitlines():
            line = raw.strip()
            if current is None:
                if line.startswith("$ "):
                    current = [line[2:]]
                else:
                    continue
            else:
                current.append(raw)
            if _complete("\n".join(current)):
                commands.append("\n".join(current))
                current = None
        return "\n".join(commands)


def _complete(command: str) -> bool:
    """A console command ends where its quotes balance and no backslash continues it."""
    if command.rstrip().endswith("\\"):
        return False
    try:
        shlex.split(command)
    except ValueError:
        return False
    return True


def blocks(page: Path) -> Iterator[Block]:
    lines = page.read_text().splitlines()
    k = 0
    while k < len(lines):
        opening = FENCE.match(lines[k])
        if opening is None:
            k += 1
            continue
        end = next(j for j in range(k + 1, len(lines)) if lines[j].strip() == "```")
        indent = len(opening["indent"])
        body = "\n".join(ln[indent:] for ln in lines[k + 1 : end])
        before = next((lines[j] for j in range(k - 1, -1, -1) if lines[j].strip()), "")
        marker = MARKER.match(before)
        yield Block(page, k + 1, opening["info"], body, marker["reason"] if marker else None)
        k = end + 1


ALL = [b for page in PAGES for b in blocks(page) if b.is_command()]
RUN = [b for b in ALL if b.excuse is None]


def test_every_marker_excuses_a_command_block() -> None:
    """A marker that precedes no command block (a block moved, or retagged) is stale."""
    stale = []
    for page in PAGES:
        lines = page.read_text().splitlines()
        starts = {b.line for b in blocks(page) if b.is_command()}
        for k, line in enumerate(lines):
            if MARKER.match(line):
                after = next(j for j in range(k + 1, len(lines)) if lines[j].strip())
                if after + 1 not in starts:
                    stale.append(f"{page.relative_to(ROOT)}:{k + 1}")
    assert stale == []


def test_the_docs_have_blocks_run_and_blocks_excused() -> None:
    pages = {b.page.name for b in RUN}
    assert {"api.md", "cli.md", "operations.md"} <= pages
    assert len(ALL) > len(RUN) > 5


def shims(bin_dir: Path) -> None:
    """The three programs and ``python`` as this clone's code, whatever the venv holds."""
    bin_dir.mkdir()
    for program, module in {**PROGRAMS, "python": None}.items():
        run = f'"{sys.executable}"' + (f" -m {module}" if module else "")
        path = bin_dir / program
        path.write_text(f'#!/bin/sh\nPYTHONPATH="{ROOT}" exec {run} "$@"\n')
        path.chmod(0o755)


def scratch(tmp_path: Path) -> Path:
    work = tmp_path / "work"
    work.mkdir()
    for entry in ROOT.iterdir():
        if entry.name not in {".git", ".venv"}:
            (work / entry.name).symlink_to(entry)
    return work


@pytest.mark.parametrize("page", sorted({b.page for b in RUN}), ids=lambda p: p.name)
def test_the_command_blocks_of_a_page_run(page: Path, tmp_path: Path) -> None:
    work = scratch(tmp_path)
    shims(tmp_path / "bin")
    server = ThreadServer(Settings(db_path=work / "ephe.sqlite3")).start()
    env = {
        "PATH": f"{tmp_path / 'bin'}{os.pathsep}{os.environ.get('PATH', '/usr/bin:/bin')}",
        "HOME": str(tmp_path),
        "WORK": str(work),
        "EPHE_SERVER": server.url,
        "EPHE_DB": str(work / "ephe.sqlite3"),
        "OPENBLAS_NUM_THREADS": "1",
    }
    try:
        for block in (b for b in RUN if b.page == page):
            script = block.script().replace(DOCS_ADDRESS, server.url)
            done = subprocess.run(
                ["bash", "-euo", "pipefail", "-c", script],
                cwd=work,
                env=env,
                capture_output=True,
                text=True,
                timeout=BLOCK_TIMEOUT,
                check=False,
            )
            assert done.returncode == 0, (
                f"{block.where} failed ({done.returncode}):\n{script}\n{done.stdout}{done.stderr}"
            )
    finally:
        server.stop()
