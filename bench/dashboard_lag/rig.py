"""The rig of the dashboard benchmark: Chromium, ports, the measured process, the synthetic
agent, and what each tab records."""

from __future__ import annotations

import json
import math
import os
import random
import socket
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-unsafe-swiftshader",
]

# In each page: every 25 ms, read the returns plot's mean series (labelled "mean <slot>") and
# stamp each point not seen before with the browser's clock.
# In each page: every 25 ms, read the returns plot's mean series (labelled "mean <slot>") and
# stamp each point not seen before with the browser's clock.
RECORDER = """
() => {
  if (window.__lag) return;
  const seen = new Set();
  window.__lag = [];
  setInterval(() => {
    const plots = window.__viserTestpoints?.uplots ?? {};
    const now = Date.now() / 1000;
    for (const {chart} of Object.values(plots)) {
      chart.series.forEach((s, k) => {
        if (!String(s.label ?? "").startsWith("mean ")) return;
        const ys = chart.data[k], xs = chart.data[0];
        for (let i = 0; i < ys.length; i++) {
          const y = ys[i];
          if (!Number.isFinite(y)) continue;
          const key = xs[i] + ":" + y;
          if (seen.has(key)) continue;
          seen.add(key);
          window.__lag.push([Math.round(xs[i]), y, now]);
        }
      });
    }
  }, 25);
}
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_http(url: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    with httpx.Client(timeout=1) as http:  # one client: each loads the TLS trust store
        while time.monotonic() < deadline:
            try:
                if http.get(url).status_code < 500:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.1)
    raise RuntimeError(f"{url} did not answer")


class ProcStat:
    """CPU time and RSS of another process, from /proc."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.tick = os.sysconf("SC_CLK_TCK")

    def cpu_seconds(self) -> float:
        fields = Path(f"/proc/{self.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / self.tick  # utime + stime

    def rss_mb(self) -> float:
        for line in Path(f"/proc/{self.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
        return float("nan")

    def measure(self, seconds: float) -> dict[str, float]:
        """% of one core over ``seconds``, and RSS at the end (and its peak on the way)."""
        c0, t0 = self.cpu_seconds(), time.monotonic()
        peak = self.rss_mb()
        end = t0 + seconds
        while time.monotonic() < end:
            time.sleep(min(1.0, end - time.monotonic()))
            peak = max(peak, self.rss_mb())
        c1, t1 = self.cpu_seconds(), time.monotonic()
        return {
            "cpu_percent": 100.0 * (c1 - c0) / (t1 - t0),
            "rss_mb": self.rss_mb(),
            "rss_peak_mb": peak,
            "seconds": t1 - t0,
        }


def experiment_body(k: int, n: int) -> dict[str, Any]:
    methods = ("ephe-ab-mean", "ephe-ab-sd", "ephe-cw", "fem", "pgpe")
    method = methods[k % len(methods)]
    options = {"alpha_eta": 1e-2, "alpha_sigma": 1e-3} if method == "pgpe" else {}
    return {
        "name": f"bench {k} {method}",
        "task": "quadratic",
        "method": method,
        "param_names": ["a", "b", "c"],
        "eta0": [0.0, 0.0, 0.0],
        "sigma0": [2.0, 2.0, 2.0],
        "n_per_iteration": n,
        "options": options,
        "max_iterations": 100_000,
        "seed": k + 1,
    }


def agent_process(url: str, ids: list[int], period: float, seconds: float) -> None:
    """Answer each experiment's samples, one iteration per ``period`` s each, staggered."""

    def work(experiment_id: int, offset: float) -> None:
        rng = random.Random(experiment_id)
        with httpx.Client(base_url=url, timeout=30) as http:
            start = time.monotonic() + offset
            end = time.monotonic() + seconds
            k = 0
            while True:
                due = start + k * period
                if due > end:
                    return
                time.sleep(max(0.0, due - time.monotonic()))
                lease = http.post(
                    f"/api/experiments/{experiment_id}/samples",
                    json={"count": 1000, "agent": f"bench-{experiment_id}"},
                ).json()
                for s in lease["samples"]:
                    theta = np.asarray(s["theta"])
                    ret = 100.0 * math.exp(-0.125 * float(np.sum((theta - 1.0) ** 2)))
                    ret += 1e-3 + 1e-6 * rng.random()
                    http.post(f"/api/samples/{s['id']}/result", json={"return": ret})
                k += 1

    threads = [
        threading.Thread(target=work, args=(e, period * k / len(ids))) for k, e in enumerate(ids)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()


_CHECKBOXES = """
() => Object.fromEntries([...document.querySelectorAll('input[type=checkbox]')].map(i => {
  let row = i;
  for (let k = 0; k < 6 && row.parentElement; k++) row = row.parentElement;
  const m = /^#(\\d+) /.exec(row.innerText.trim());
  return m ? [m[1], [i.id, i.checked]] : null;
}).filter(Boolean))
"""


def select_in_tab(page: Any, wanted: list[int], all_ids: list[int]) -> None:
    """Tick ``wanted`` and untick the rest under "Compare", clicking the checkboxes (each
    row of the list is labelled "#<id> <method>")."""
    page.wait_for_function(
        f"() => Object.keys(({_CHECKBOXES})()).length >= {len(all_ids)}", timeout=60_000
    )
    # Untick first: a view compares at most 10 curves at once.
    for tick in (False, True):
        for experiment_id in all_ids:
            box_id, checked = page.evaluate(_CHECKBOXES)[str(experiment_id)]
            if checked != (experiment_id in wanted) and (experiment_id in wanted) == tick:
                page.locator(f'[id="{box_id}"]').click()
    page.wait_for_function(
        f"() => {{ const b = ({_CHECKBOXES})(); return {json.dumps([str(e) for e in wanted])}"
        ".every(k => b[k] && b[k][1]) && Object.values(b).filter(v => v[1]).length === "
        f"{len(wanted)}; }}",
        timeout=30_000,
    )
