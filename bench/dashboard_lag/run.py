"""The benchmark's run: start the processes, open the tabs, measure idle and busy, then split
each update's lag with the dashboard's trace (see the package's documentation)."""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from bench.dashboard_lag.rig import (
    CHROMIUM,
    FLAGS,
    RECORDER,
    ProcStat,
    agent_process,
    experiment_body,
    free_port,
    select_in_tab,
    wait_http,
)
from ephe.subprocesses import end

ROOT = Path(__file__).resolve().parents[2]
_ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m bench.dashboard_lag")
    p.add_argument("--experiments", type=int, default=20)
    p.add_argument("--tabs", type=int, default=4)
    p.add_argument("--n", type=int, default=5, help="samples per iteration")
    p.add_argument("--period", type=float, default=1.0, help="s between an experiment's updates")
    p.add_argument("--idle", type=float, default=20.0, help="s of the idle measurement")
    p.add_argument("--busy", type=float, default=60.0, help="s of the busy measurement")
    p.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "dashboard_lag.json")
    return p


@dataclass
class Measured:
    shares: list[list[int]]  # the experiments each tab compares
    arrivals: list[list[list[float]]]  # per tab: (iteration, mean, browser time)
    rebuilds: list[int]  # charts rebuilt per tab
    histories: dict[int, list[dict[str, Any]]]
    trace: dict[str, Any]
    started: float
    idle: dict[str, float]
    busy: dict[str, float]


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def _spawn(command: list[str]) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        command, cwd=ROOT, env=_ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )


@contextmanager
def _processes() -> Iterator[list[subprocess.Popen[bytes]]]:
    procs: list[subprocess.Popen[bytes]] = []
    try:
        yield procs
    finally:
        for proc in reversed(procs):
            end(proc, grace=15.0)


def _measure(args: argparse.Namespace) -> Measured:
    tmp = Path(tempfile.mkdtemp(prefix="ephe-bench-"))
    server_port, dash_port = free_port(), free_port()
    url = f"http://127.0.0.1:{server_port}"
    with _processes() as procs:
        procs.append(
            _spawn(
                [
                    sys.executable,
                    "-m",
                    "server",
                    "--port",
                    str(server_port),
                    "--db",
                    str(tmp / "b.db"),
                ]
            )
        )
        wait_http(url + "/healthz")
        ids = [
            httpx.post(url + "/api/experiments", json=experiment_body(k, args.n)).json()["id"]
            for k in range(args.experiments)
        ]
        trace = tmp / "trace.json"
        command = [sys.executable, "-m", "web", "--server", url, "--port", str(dash_port)]
        procs.append(_spawn([*command, "--trace", str(trace)]))
        wait_http(f"http://127.0.0.1:{dash_port}")
        shares = [ids[t :: args.tabs] for t in range(args.tabs)]
        measured = _watch(
            args, url, f"http://127.0.0.1:{dash_port}", ids, shares, procs[-1].pid, tmp
        )
        measured.histories = {
            e: httpx.get(f"{url}/api/experiments/{e}/history").json() for e in ids
        }
    measured.trace = json.loads(trace.read_text())
    return measured


def _watch(
    args: argparse.Namespace,
    url: str,
    page_url: str,
    ids: list[int],
    shares: list[list[int]],
    pid: int,
    tmp: Path,
) -> Measured:
    """Open the tabs, measure idle, run the agent and measure busy; what the tabs saw."""
    from playwright.sync_api import sync_playwright

    stat = ProcStat(pid)
    with sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(
            str(tmp / "profile"),
            executable_path=CHROMIUM,
            headless=True,
            args=FLAGS,
            viewport={"width": 1400, "height": 900},
        )
        pages = []
        for share in shares:
            page = context.new_page()
            page.goto(page_url)
            page.wait_for_function(
                "() => Object.keys(window.__viserTestpoints?.uplots ?? {}).length >= 2",
                timeout=120_000,
            )
            select_in_tab(page, share, ids)
            pages.append(page)
        for page in pages:
            page.evaluate(RECORDER)
        time.sleep(3.0)
        idle = stat.measure(args.idle)
        started = time.time()
        agent = mp.get_context("spawn").Process(
            target=agent_process, args=(url, ids, args.period, args.busy)
        )
        agent.start()
        busy = stat.measure(args.busy)
        agent.join(60)
        time.sleep(2.0)  # the last updates reach the pages
        arrivals = [page.evaluate("() => window.__lag") for page in pages]
        # Charts rebuilt in the pages (a range or the set of curves changed), per tab.
        rebuilds = [
            page.evaluate(
                "() => Object.values(window.__viserTestpoints?.uplots ?? {})"
                ".reduce((n, p) => n + p.createCount - 1, 0)"
            )
            for page in pages
        ]
        context.close()
    return Measured(shares, arrivals, rebuilds, {}, {}, started, idle, busy)


def _lags(m: Measured) -> tuple[list[float], dict[str, list[float]], list[list[float]], int]:
    """Each update's lag in its tab, its three parts, the samples' rows, and how many no tab
    ever showed."""
    received = {(int(e), int(i)): float(t) for e, i, t in m.trace["received"]}
    # viser numbers clients as they connect: the tabs were opened in order.
    clients = sorted({int(c) for c, _, _, _ in m.trace["pushed"]})
    pushed = {(clients.index(int(c)), int(e), int(i)): float(t) for c, e, i, t in m.trace["pushed"]}
    lags: list[float] = []
    # tab, experiment, iteration, finished_at, lag, server part, dashboard part
    rows: list[list[float]] = []
    parts: dict[str, list[float]] = {"server": [], "dashboard": [], "browser": []}
    missing = 0
    for tab, (share, seen) in enumerate(zip(m.shares, m.arrivals, strict=True)):
        # (iteration, mean) → when the page first had it
        first: dict[tuple[int, float], float] = {}
        for iteration, mean, at in seen:
            first.setdefault((int(iteration), float(mean)), float(at))
        for experiment_id in share:
            for h in m.histories[experiment_id]:
                if h["finished_at"] < m.started:
                    continue
                shown = first.get((h["iteration"], h["mean"]))
                if shown is None:
                    missing += 1
                    continue
                lags.append(shown - h["finished_at"])
                got = received.get((experiment_id, h["iteration"]))
                sent = pushed.get((tab, experiment_id, h["iteration"]))
                if got is None or sent is None:
                    continue
                parts["server"].append(got - h["finished_at"])
                parts["dashboard"].append(sent - got)
                parts["browser"].append(shown - sent)
                row = [tab, experiment_id, h["iteration"], h["finished_at"], lags[-1]]
                rows.append([*row, got - h["finished_at"], sent - got])
    return lags, parts, rows, missing


def _result(args: argparse.Namespace, argv: list[str] | None, m: Measured) -> dict[str, Any]:
    lags, parts, rows, missing = _lags(m)
    return {
        "command": "python -m bench.dashboard_lag " + " ".join(argv or sys.argv[1:]),
        "experiments": args.experiments,
        "tabs": args.tabs,
        "n_per_iteration": args.n,
        "period_s": args.period,
        "updates": len(lags) + missing,
        "updates_per_s": (len(lags) + missing) / args.busy,
        "missing": missing,
        "lag_p50_s": percentile(lags, 50),
        "lag_p99_s": percentile(lags, 99),
        "lag_max_s": max(lags) if lags else float("nan"),
        **{
            f"{name}_part_{stat}_s": value
            for name, values in parts.items()
            for stat, value in (
                ("p50", percentile(values, 50)),
                ("p99", percentile(values, 99)),
                ("max", max(values) if values else float("nan")),
            )
        },
        "chart_rebuilds_per_tab": m.rebuilds,
        "idle": m.idle,
        "busy": m.busy,
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
        "samples": sorted(rows, key=lambda r: r[3]),
    }


def _print(result: dict[str, Any]) -> None:
    print(
        f"{result['experiments']} experiments, {result['tabs']} tabs, {result['updates']} "
        f"updates ({result['updates_per_s']:.1f}/s), {result['missing']} not seen"
    )
    print(f"{'':18}{'p50':>9}{'p99':>9}{'max':>9}")
    for name, key in (
        ("lag (s)", "lag"),
        (" server", "server_part"),
        (" dashboard", "dashboard_part"),
        (" browser", "browser_part"),
    ):
        worst = result.get(f"{key}_max_s", float("nan"))
        print(f"{name:18}{result[f'{key}_p50_s']:9.3f}{result[f'{key}_p99_s']:9.3f}{worst:9.3f}")
    print(f"{'':18}{'CPU %':>9}{'RSS MB':>9}{'peak':>9}")
    for name, m in (("dashboard idle", result["idle"]), ("dashboard busy", result["busy"])):
        print(f"{name:18}{m['cpu_percent']:9.1f}{m['rss_mb']:9.1f}{m['rss_peak_mb']:9.1f}")


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    result = _result(args, argv, _measure(args))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    _print(result)
    print(f"wrote {args.out}")
    return 0
