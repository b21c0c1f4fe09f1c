"""The examples the docs show are run, not just read."""

from __future__ import annotations

import subprocess
import sys

from tests import loopback
from tests.servers import ROOT, ThreadServer, experiment_body


def test_the_standard_library_agent_runs_an_experiment_to_the_end(live: ThreadServer) -> None:
    body = experiment_body(method="ephe", n_per_iteration=6, max_iterations=3, sigma0=[2.0, 2.0])
    eid = loopback.post(f"{live.url}/api/experiments", json=body, timeout=10).json()["id"]
    script = ROOT / "docs" / "examples" / "own_agent.py"
    # the docs promise a complete agent in under 40 lines: every line counts
    assert len(script.read_text().splitlines()) < 40
    done = subprocess.run(
        [sys.executable, str(script), live.url, str(eid)], timeout=60, check=False
    )
    assert done.returncode == 0
    history = loopback.get(f"{live.url}/api/experiments/{eid}/history", timeout=10).json()
    assert [h["iteration"] for h in history] == [0, 1, 2]
    agents = loopback.get(f"{live.url}/api/experiments/{eid}", timeout=10).json()["agents"]
    assert [a["name"] for a in agents] == ["my-robot"]
