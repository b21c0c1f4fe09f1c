"""bench.compare.screen runs its variants in one lockstep and prints one row pair per variant."""

from __future__ import annotations

import pytest

from bench.compare.screen import main, parse_line


def test_a_variant_names_its_method_and_options() -> None:
    line = parse_line('m=ephe-cw-mirrored:{"history": 1}')
    assert (line.key, line.method, dict(line.options)) == ("m", "ephe-cw-mirrored", {"history": 1})
    assert dict(parse_line("cw=ephe-cw").options) == {}


def test_it_prints_success_and_mean_per_iteration(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["cartpole", "2", "2", "cw=ephe-cw", "m=ephe-cw-mirrored"]) == 0
    rows = capsys.readouterr().out.splitlines()
    assert rows[0].startswith("cartpole: 2 runs, 2 iterations")
    assert [r.split()[:2] for r in rows[1::2]] == [["cw", "success"], ["m", "success"]]
    assert all(len(r.split()) == 3 for r in rows[2::2])  # "mean" and two iterations
