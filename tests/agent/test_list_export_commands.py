"""``ephe-agent list`` and ``ephe-agent export`` against a learner on loopback."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import httpx
import pytest

from agent.commands.cli import run
from ephe.contract.exits import EXIT_OK, EXIT_REFUSED, EXIT_UNREACHABLE
from tests.servers import ThreadServer, experiment_body, free_port


def make(client: httpx.Client, **overrides: object) -> int:
    r = client.post("/api/experiments", json=experiment_body(**overrides))
    assert r.status_code == 201, r.text
    return int(r.json()["id"])


def test_list_shows_a_table_filters_and_json(
    live: ThreadServer, client: httpx.Client, capsys: pytest.CaptureFixture[str]
) -> None:
    a = make(client, name="swing one", tags=["swing"])
    b = make(client, name="cart two")
    client.post(f"/api/experiments/{b}/archive")
    assert run(["list", "--server", live.url, "--quiet"]) == EXIT_OK
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["id", "name", "task", "method", "status", "iteration", "tags"]
    assert len(lines) == 2 and lines[1].split()[:3] == [str(a), "swing", "one"]
    assert lines[1].split()[-1] == "swing"
    assert run(["list", "--server", live.url, "--archived", "include", "--json", "--quiet"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert [e["id"] for e in listed] == [a, b] and listed[1]["archived_at"] is not None
    assert run(["list", "--server", live.url, "--archived", "only", "--quiet"]) == 0
    assert "running (archived)" in capsys.readouterr().out
    assert run(["list", "--server", live.url, "--search", "SWING", "--json", "--quiet"]) == 0
    assert [e["id"] for e in json.loads(capsys.readouterr().out)] == [a]
    make(client)
    assert run(["list", "--server", live.url, "--limit", "1", "--quiet"]) == 0
    assert "(1 of 2; --limit shows more)" in capsys.readouterr().out


def test_list_exit_statuses(live: ThreadServer, capsys: pytest.CaptureFixture[str]) -> None:
    assert run(["list", "--server", live.url, "--tag", "no spaces", "--quiet"]) == EXIT_REFUSED
    dead = f"http://127.0.0.1:{free_port()}"
    argv = ["list", "--server", dead, "--retry-budget", "0", "--quiet"]
    assert run(argv) == EXIT_UNREACHABLE


def test_export_to_stdout_and_to_a_file(
    live: ThreadServer,
    client: httpx.Client,
    capsysbinary: pytest.CaptureFixture[bytes],
    tmp_path: Path,
) -> None:
    eid = make(client, param_names=["p", "q"])
    assert run(["export", str(eid), "--server", live.url, "--quiet"]) == EXIT_OK
    rows = list(csv.DictReader(io.StringIO(capsysbinary.readouterr().out.decode())))
    assert len(rows) == 4 and {"theta.p", "theta.q"} <= set(rows[0])
    out = tmp_path / "e.jsonl"
    argv = ["export", str(eid), "--format", "jsonl", "--out", str(out), "--server", live.url]
    assert run([*argv, "--quiet"]) == EXIT_OK
    records = [json.loads(x)["record"] for x in out.read_text().splitlines()]
    assert records == ["experiment"] + ["sample"] * 4
    assert not (tmp_path / "e.jsonl.part").exists()
    missing = tmp_path / "none.csv"
    argv = ["export", "999", "--out", str(missing), "--server", live.url, "--quiet"]
    assert run(argv) == EXIT_REFUSED
    assert not missing.exists() and not (tmp_path / "none.csv.part").exists()
