"""The conventions of the three command lines: environment variables declared on their options
and shown in --help, a bad value from the environment a one-line usage error, the exit statuses
of ephe.contract.exits, log lines, and docs/cli.md saying all of it."""

from __future__ import annotations

import argparse
import io
import json
import logging
import re
import subprocess
import sys
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path

import pytest

from agent.commands.cli import build_parser as agent_parser
from ephe.cli.logs import JsonLines, LogSettings, configure
from ephe.cli.options import Parser, says_default, shown
from ephe.contract import exits
from server.cli import build_parser as server_parser
from tests.servers import ROOT, free_port
from web.cli import build_parser as dashboard_parser

CLI_DOC = (ROOT / "docs" / "cli.md").read_text()


def commands() -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """Every (sub)command's parser, by the name a person types."""
    for parser in (server_parser(), agent_parser(), dashboard_parser()):
        yield parser.prog, parser
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    yield f"{parser.prog} {name}", sub


COMMANDS = dict(commands())


def run(*argv: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, *argv],
        cwd=ROOT,
        env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT), **(env or {})},
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


@pytest.mark.parametrize(
    ("argv", "variable"),
    [
        (["-m", "server"], {"EPHE_PORT": "abc"}),
        (["-m", "agent", "sim", "--experiment", "1"], {"EPHE_RETRY_BUDGET": "soon"}),
        (["-m", "web"], {"EPHE_LOG_LEVEL": "loud"}),
    ],
    ids=["server", "agent", "dashboard"],
)
def test_a_bad_value_from_the_environment_is_a_one_line_usage_error(
    argv: list[str], variable: dict[str, str]
) -> None:
    done = run(*argv, env=variable)
    assert done.returncode == exits.EXIT_USAGE
    (line,) = done.stderr.strip().splitlines()
    (name, value), *_ = variable.items()
    assert f"{name}={value!r} (from the environment)" in line


def test_the_command_line_overrides_the_environment() -> None:
    p = Parser(prog="t", environ={"T_PORT": "9", "T_HOSTS": "a,b"})
    p.option("--port", env="T_PORT", type=int, default=1, help="port")
    p.option("--host", env="T_HOSTS", append=True, help="hosts")
    assert vars(p.parse_args([])) == {"port": 9, "host": ["a", "b"]}
    assert vars(p.parse_args(["--port", "3", "--host", "c"])) == {"port": 3, "host": ["c"]}
    assert vars(Parser(prog="u", environ={}).parse_args([])) == {}


def env_vars(parser: argparse.ArgumentParser) -> list[str]:
    return [v.name for v in getattr(parser, "env_vars", [])]


@pytest.mark.parametrize(
    ("command", "wanted"),
    [
        ("ephe-server", {"EPHE_DB", "EPHE_HOST", "EPHE_PORT", "EPHE_TOKEN", "EPHE_LOG_LEVEL"}),
        ("ephe-agent sim", {"EPHE_SERVER", "EPHE_TOKEN", "EPHE_RETRY_BUDGET"}),
        ("ephe-agent create", {"EPHE_SERVER", "EPHE_TOKEN"}),
        ("ephe-agent bridge", {"EPHE_SERVER", "EPHE_TOKEN"}),
        ("ephe-dashboard", {"EPHE_SERVER", "EPHE_TOKEN", "EPHE_DASHBOARD_TOKEN"}),
    ],
)
def test_help_names_each_environment_variable_beside_its_option(
    command: str, wanted: set[str]
) -> None:
    parser = COMMANDS[command]
    text = " ".join(parser.format_help().split())
    assert wanted <= set(env_vars(parser))
    for var in getattr(parser, "env_vars", []):
        if var.flag is not None:
            assert re.search(rf"{re.escape(var.flag)} .*?\(env {var.name}[;)]", text)
    assert "environment variables:" in text


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_help_shows_every_default(command: str) -> None:
    parser = COMMANDS[command]
    formatter = parser._get_formatter()
    for action in parser._actions:
        if not action.option_strings or action.default in (None, False, [], argparse.SUPPRESS):
            continue
        if says_default(action.help or ""):
            continue  # the help says the default in words ("default: the task's")
        help_text = formatter._expand_help(action)  # type: ignore[attr-defined]
        assert f"default {shown(action.default)}".replace("%%", "%") in help_text, (
            f"{command} {action.option_strings[0]}: {help_text}"
        )


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_docs_cli_lists_every_option_and_variable(command: str) -> None:
    parser = COMMANDS[command]
    assert f"`{command}`" in CLI_DOC, f"docs/cli.md has no section on {command}"
    for action in parser._actions:
        for flag in action.option_strings:
            if flag.startswith("--") and flag not in ("--help", "--version"):
                assert f"`{flag}" in CLI_DOC, f"docs/cli.md does not mention {command} {flag}"
    for name in env_vars(parser):
        assert f"`{name}`" in CLI_DOC, f"docs/cli.md does not mention {name}"


def test_docs_cli_lists_every_exit_status() -> None:
    for name, status in vars(exits).items():
        if name.startswith("EXIT_") and isinstance(status, int):
            assert re.search(rf"\| {status} \| `{name}` \|", CLI_DOC), name


def test_a_sim_worker_says_at_once_that_the_server_is_unreachable_then_gives_up() -> None:
    url = f"http://127.0.0.1:{free_port()}"  # nothing listens there
    done = run(
        *("-m", "agent", "sim", "--server", url, "--experiment", "1", "--retry-budget", "1.5"),
        env={"EPHE_LOG_FORMAT": "json"},
    )
    assert done.returncode == exits.EXIT_UNREACHABLE, done.stderr
    events = [json.loads(line) for line in done.stderr.splitlines()]
    assert {e["logger"] for e in events} == {"ephe.agent", "ephe.client"}
    warning = next(e for e in events if e["level"] == "WARNING")
    assert warning["url"] == url and "ConnectError" in warning["reason"]
    assert url in warning["message"] and "ConnectError" in warning["message"]
    start = datetime.fromisoformat(events[0]["time"])
    assert (datetime.fromisoformat(warning["time"]) - start).total_seconds() < 1.0
    assert events[-1]["level"] == "ERROR" and url in events[-1]["message"]


def test_json_lines_carry_time_level_logger_message_and_fields() -> None:
    out = io.StringIO()
    configure(LogSettings(level="debug", format="json"), stream=out)
    try:
        logging.getLogger("ephe.test").info("leased %d", 3, extra={"experiment": 7})
        logging.getLogger("ephe.test").debug("two\nlines")
    finally:
        configure(LogSettings())
    first, second = (json.loads(line) for line in out.getvalue().splitlines())
    assert first["level"] == "INFO" and first["logger"] == "ephe.test"
    assert first["message"] == "leased 3" and first["experiment"] == 7
    assert datetime.fromisoformat(first["time"]).tzinfo is not None
    assert second["message"] == "two\nlines"
    record = logging.LogRecord("x", logging.ERROR, __file__, 1, "m", None, None)
    assert set(json.loads(JsonLines().format(record))) == {"time", "level", "logger", "message"}


def test_the_cli_page_is_linked_from_the_readme() -> None:
    assert "(docs/cli.md)" in (ROOT / "README.md").read_text()
    assert Path(ROOT / "docs" / "cli.md").exists()


def test_the_server_logs_json_lines_for_a_container(tmp_path: Path) -> None:
    """With EPHE_LOG_FORMAT=json every line the server writes is one JSON event, uvicorn's too."""
    port = free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "server", "--port", str(port), "--db", str(tmp_path / "s.db")],
        cwd=ROOT,
        env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT), "EPHE_LOG_FORMAT": "json"},
        stderr=subprocess.PIPE,
        text=True,
    )
    assert server.stderr is not None
    events = []
    try:
        for line in server.stderr:
            events.append(json.loads(line))
            if "running on" in events[-1]["message"].lower():
                break
    finally:
        server.terminate()
        server.wait(30)
    assert events and all({"time", "level", "logger", "message"} <= set(e) for e in events)
    assert f"127.0.0.1:{port}" in events[-1]["message"]
    assert {e["logger"] for e in events} == {"uvicorn.error"}
