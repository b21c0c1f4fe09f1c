"""``ephe-agent label``, ``archive``, ``unarchive``, ``delete`` and ``create --tag --note``
against a learner on loopback."""

from __future__ import annotations

import httpx
import pytest

from agent.commands.cli import run
from ephe.contract.exits import EXIT_OK, EXIT_REFUSED, EXIT_UNREACHABLE, EXIT_USAGE
from tests.servers import ThreadServer, experiment_body, free_port


def make(client: httpx.Client, **overrides: object) -> int:
    r = client.post("/api/experiments", json=experiment_body(**overrides))
    assert r.status_code == 201, r.text
    return int(r.json()["id"])


def test_label_changes_what_it_names_and_keeps_the_rest(
    live: ThreadServer, client: httpx.Client
) -> None:
    eid = make(client, name="old", tags=["a"], note="kept")
    at = ["--server", live.url, "--quiet"]
    assert run(["label", str(eid), "--tag", "x", "--tag", "y", *at]) == EXIT_OK
    e = client.get(f"/api/experiments/{eid}").json()
    assert (e["name"], e["tags"], e["note"]) == ("old", ["x", "y"], "kept")
    assert run(["label", str(eid), "--name", "new", "--note", "", *at]) == EXIT_OK
    e = client.get(f"/api/experiments/{eid}").json()
    assert (e["name"], e["tags"], e["note"]) == ("new", ["x", "y"], "")
    assert run(["label", str(eid), "--no-tags", *at]) == EXIT_OK
    assert client.get(f"/api/experiments/{eid}").json()["tags"] == []


def test_label_refusals_change_nothing(
    live: ThreadServer, client: httpx.Client, capsys: pytest.CaptureFixture[str]
) -> None:
    eid = make(client, tags=["a"])
    at = ["--server", live.url, "--quiet"]
    assert run(["label", str(eid), *at]) == EXIT_USAGE
    assert run(["label", str(eid), "--tag", "b", "--no-tags", *at]) == EXIT_USAGE
    capsys.readouterr()
    assert run(["label", str(eid), "--tag", "no spaces", *at]) == EXIT_REFUSED
    assert "tags.0" in capsys.readouterr().err
    assert run(["label", "999", "--tag", "b", *at]) == EXIT_REFUSED
    assert client.get(f"/api/experiments/{eid}").json()["tags"] == ["a"]


def test_archive_and_unarchive(live: ThreadServer, client: httpx.Client) -> None:
    eid = make(client)
    at = ["--server", live.url, "--quiet"]
    assert run(["archive", str(eid), *at]) == EXIT_OK
    assert client.get(f"/api/experiments/{eid}").json()["archived_at"] is not None
    assert client.get("/api/experiments").json() == []
    assert run(["unarchive", str(eid), *at]) == EXIT_OK
    assert client.get(f"/api/experiments/{eid}").json()["archived_at"] is None
    assert run(["archive", "999", *at]) == EXIT_REFUSED


def test_delete_is_refused_naming_the_live_leases_unless_forced(
    live: ThreadServer, client: httpx.Client, capsys: pytest.CaptureFixture[str]
) -> None:
    eid = make(client)
    r = client.post(f"/api/experiments/{eid}/samples", json={"count": 1, "agent": "robot-7"})
    assert r.status_code == 200 and len(r.json()["samples"]) == 1
    at = ["--server", live.url, "--quiet"]
    capsys.readouterr()
    assert run(["delete", str(eid), *at]) == EXIT_REFUSED
    said = capsys.readouterr().err
    assert "robot-7" in said and "live leases" in said
    assert client.get(f"/api/experiments/{eid}").status_code == 200
    assert run(["delete", str(eid), "--force", *at]) == EXIT_OK
    assert client.get(f"/api/experiments/{eid}").status_code == 404
    assert run(["delete", str(eid), *at]) == EXIT_REFUSED
    dead = ["--server", f"http://127.0.0.1:{free_port()}", "--retry-budget", "0", "--quiet"]
    assert run(["archive", "1", *dead]) == EXIT_UNREACHABLE


def test_create_sets_tags_and_note_and_a_resume_replaces_them(
    live: ThreadServer, client: httpx.Client, capsys: pytest.CaptureFixture[str]
) -> None:
    at = ["--server", live.url, "--quiet"]
    argv = ["create", "--task", "pendulum", "--name", "swing", "--tag", "a", "--tag", "b"]
    assert run([*argv, "--note", "first", *at]) == EXIT_OK
    eid = int(capsys.readouterr().out)
    e = client.get(f"/api/experiments/{eid}").json()
    assert (e["tags"], e["note"]) == (["a", "b"], "first")
    again = ["create", "--task", "pendulum", "--name", "swing", "--note", "second", *at]
    assert run(again) == EXIT_OK
    assert int(capsys.readouterr().out) == eid
    e = client.get(f"/api/experiments/{eid}").json()
    assert (e["tags"], e["note"]) == (["a", "b"], "second")
    assert run(["create", "--task", "pendulum", "--name", "plain", *at]) == EXIT_OK
    plain = client.get(f"/api/experiments/{int(capsys.readouterr().out)}").json()
    assert (plain["tags"], plain["note"]) == ([], "")
