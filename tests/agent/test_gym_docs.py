"""docs/gymnasium.md's Python examples run, and say what they claim."""

from __future__ import annotations

import contextlib
import io
import re

import pytest

from tests.servers import ROOT

PAGE = ROOT / "docs" / "gymnasium.md"


def blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)


def run(code: str) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(PAGE), "exec"), {})
    return out.getvalue()


def test_the_page_has_its_three_examples() -> None:
    assert len(blocks()) == 3
    assert "pip install -e '.[gymnasium]'" in PAGE.read_text()


def test_the_single_env_example_runs() -> None:
    printed = run(blocks()[0]).split()
    assert printed[:4] == ["1000", "(400,", "600,", "3)"]


def test_the_lab_policy_example_returns_the_rollouts_return() -> None:
    env_total, rollout_total = (float(v) for v in run(blocks()[1]).split())
    assert env_total == pytest.approx(rollout_total, rel=1e-12)
    assert env_total > 0.0


def test_the_vector_env_example_runs() -> None:
    assert run(blocks()[2]).split() == ["(64,", "2)", "(64,)"]
