"""Start the whole lab on this machine: server, demo experiments with sim workers, dashboard.

Run through ``scripts/lab`` (which sets up the virtual environment first). Every process is a
child of this one in its own process group, so Ctrl-C reaches only this supervisor, which then
stops them in order: workers first (they finish and post the batch in hand), then the dashboard,
then the server (which closes its SQLite file cleanly). The next start resumes: the server reopens
the same file and each demo worker picks up its unfinished experiment by name.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run as a script: the checkout's ephe.contract, not an installed one

from ephe.contract import DEFAULT_METHOD  # noqa: E402

#: The paper's comparisons a newcomer sees first (issue: "one command to a running lab").
#: The lab's default method (what ``ephe-agent run`` uses without --method) on two tasks, beside
#: the paper's EPHE-AB-mean and PGPE.
DEMOS: tuple[tuple[str, str, str], ...] = (
    ("cartpole", DEFAULT_METHOD, f"demo cart-pole {DEFAULT_METHOD.upper()}"),
    ("cartpole", "ephe-ab-mean", "demo cart-pole EPHE-AB-mean"),
    ("cartpole", "pgpe", "demo cart-pole PGPE"),
    ("balancer", DEFAULT_METHOD, f"demo balancer {DEFAULT_METHOD.upper()}"),
)


@dataclass
class Child:
    name: str
    proc: subprocess.Popen[bytes]


def tool(module: str) -> list[str]:
    """Run a component as ``python -m`` of this interpreter, so the lab runs this checkout."""
    return [sys.executable, "-m", module]


def spawn(name: str, argv: list[str], log: Path) -> Child:
    log.parent.mkdir(parents=True, exist_ok=True)
    out = log.open("ab")
    proc = subprocess.Popen(
        argv, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
    )
    return Child(name, proc)


def get_json(url: str, token: str | None) -> Any:
    req = urllib.request.Request(url)
    if token:
        req.add_header("Authorization", f"Bearer {token}")
    with urllib.request.urlopen(req, timeout=5) as r:
        return json.loads(r.read())


def wait_healthy(url: str, child: Child, seconds: float = 60) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if child.proc.poll() is not None:
            raise SystemExit(f"lab: {child.name} exited with {child.proc.returncode}; see its log")
        try:
            get_json(f"{url}/healthz", None)
            return
        except (urllib.error.URLError, OSError, ValueError):
            time.sleep(0.2)
    raise SystemExit(f"lab: {child.name} did not become healthy at {url}")


def stop(children: list[Child], sig: int, timeout: float) -> None:
    for c in children:
        if c.proc.poll() is None:
            os.killpg(c.proc.pid, sig)
    deadline = time.monotonic() + timeout
    for c in children:
        try:
            c.proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(c.proc.pid, signal.SIGKILL)
            c.proc.wait(5)


def status_line(experiments: list[dict[str, Any]]) -> str:
    parts = []
    for e in experiments:
        total = e["max_iterations"] or "∞"
        parts.append(f"#{e['id']} {e['task']}/{e['method']} {e['iteration']}/{total} {e['status']}")
    return " | ".join(parts)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--port", type=int, default=8000, help="learner server port")
    ap.add_argument("--dashboard-port", type=int, default=8080)
    ap.add_argument("--db", type=Path, default=ROOT / "ephe.sqlite3", help="the SQLite file")
    ap.add_argument("--logs", type=Path, default=ROOT / "lab-logs")
    ap.add_argument("--no-dashboard", action="store_true")
    ap.add_argument("--no-demos", action="store_true", help="server (and dashboard) only")
    return ap.parse_args(argv)


def spawn_demos(url: str, logs: Path) -> list[Child]:
    """One `ephe-agent run` per demo experiment (it creates the experiment or resumes it)."""
    workers = []
    for task, method, name in DEMOS:
        argv = [*tool("agent"), "run", "--task", task, "--method", method, "--name", name]
        workers.append(
            spawn(
                f"worker {name}",
                [*argv, "--server", url, "--quiet"],
                logs / f"{name.replace(' ', '_')}.log",
            )
        )
    print(f"sim workers      {len(workers)} demo experiments (logs in {logs})")
    return workers


def watch(url: str, token: str | None, watched: list[Child], stopping: list[bool]) -> None:
    """Print the experiments' progress when it changes, until Ctrl-C or a process exits."""
    last = ""
    while not stopping[0]:
        for c in watched:
            if c.proc.poll() is not None:
                print(f"lab: {c.name} exited with {c.proc.returncode}; stopping", flush=True)
                stopping[0] = True
        try:
            line = status_line(get_json(f"{url}/api/experiments", token))
        except (urllib.error.URLError, OSError, ValueError):
            line = last
        if line != last:
            print(line, flush=True)
            last = line
        time.sleep(1.0)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    token = os.environ.get("EPHE_TOKEN")
    url = f"http://127.0.0.1:{args.port}"
    stopping = [False]

    def on_signal(signum: int, frame: Any) -> None:
        stopping[0] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    server = spawn(
        "server",
        [*tool("server"), "--port", str(args.port), "--db", str(args.db)],
        args.logs / "server.log",
    )
    workers: list[Child] = []
    others: list[Child] = []
    try:
        wait_healthy(url, server)
        print(f"learner server   {url}   (API docs: {url}/docs, store: {args.db})", flush=True)
        if not args.no_demos:
            workers = spawn_demos(url, args.logs)
        if not args.no_dashboard:
            others.append(
                spawn(
                    "dashboard",
                    [*tool("web"), "--server", url, "--port", str(args.dashboard_port)],
                    args.logs / "dashboard.log",
                )
            )
            print(f"dashboard        http://127.0.0.1:{args.dashboard_port}", flush=True)
        print("Ctrl-C stops everything; the next start resumes where it stopped.", flush=True)
        watch(url, token, [server, *others], stopping)
    finally:
        print("stopping the workers (they post the batch in hand) ...", flush=True)
        stop(workers, signal.SIGINT, 30)
        stop(others, signal.SIGTERM, 10)
        stop([server], signal.SIGTERM, 20)
        print(f"stopped; the store is {args.db}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
