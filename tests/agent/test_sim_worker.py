"""The pure-sim worker against a real server on loopback."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from agent.seeding import episode_seeds
from agent.sim_worker import run_worker, task_for
from agent.tasks import get_task
from ephe.client import LearnerClient, parse_sse
from ephe.contract.exits import EXIT_REFUSED, EXIT_USAGE
from tests import loopback
from tests.servers import ROOT, ProcessServer, ThreadServer


def cartpole_body(**overrides: Any) -> dict[str, Any]:
    task = get_task("cartpole")
    body: dict[str, Any] = dict(task.defaults.experiment_body("ephe-ab-mean"))
    body.update({"n_per_iteration": 6, "max_iterations": 3, "seed": 11, **overrides})
    return body


def create(url: str, body: dict[str, Any]) -> dict[str, Any]:
    r = loopback.post(f"{url}/api/experiments", json=body, timeout=10)
    assert r.status_code == 201, r.text
    return r.json()  # type: ignore[no-any-return]


def history(url: str, eid: int) -> list[dict[str, Any]]:
    h = loopback.get(f"{url}/api/experiments/{eid}/history", timeout=10).json()
    return [{k: v for k, v in e.items() if k != "finished_at"} for e in h]


def test_worker_runs_an_experiment_to_the_end(live: ThreadServer) -> None:
    exp = create(live.url, cartpole_body())
    with LearnerClient(live.url) as client:
        stats = run_worker(client, exp["id"], agent="w1")
    assert stats.episodes == 18 and stats.posted == 18 and stats.refused == 0
    h = history(live.url, exp["id"])
    assert [e["iteration"] for e in h] == [0, 1, 2]
    assert loopback.get(f"{live.url}/api/experiments/{exp['id']}").json()["status"] == "finished"
    # the returns are the task's own for the seeds derived from the experiment
    samples = loopback.get(
        f"{live.url}/api/experiments/{exp['id']}/samples", params={"iteration": 0}
    ).json()["samples"]
    thetas = np.array([s["theta"] for s in samples])
    seeds = episode_seeds(exp["seed"], 0, np.arange(6))
    expected = get_task("cartpole").evaluate_seeded(thetas, seeds).returns
    assert [s["return"] for s in samples] == expected.tolist()
    assert {s["agent"] for s in samples} == {"w1"}
    # each batch posts its best episode with a trajectory for the replay
    best = loopback.get(
        f"{live.url}/api/experiments/{exp['id']}/trajectory", params={"iteration": 0}
    ).json()
    assert best["return"] == max(expected)
    traj = best["trajectory"]
    assert traj["task"] == "cartpole" and "phi" in traj["fields"]
    assert len(traj["rows"]) == len(traj["t"]) > 0


def test_results_do_not_depend_on_workers_or_batches(live: ThreadServer) -> None:
    """Seeds come from the experiment, so 1 worker × 6 and 2 workers × 4 give one history."""
    a = create(live.url, cartpole_body(name="a"))
    b = create(live.url, cartpole_body(name="b"))
    with LearnerClient(live.url) as client:
        run_worker(client, a["id"], agent="solo")
    threads = []
    for k in range(2):

        def work(k: int = k) -> None:
            with LearnerClient(live.url) as c:
                run_worker(c, b["id"], agent=f"pair-{k}", batch=4)

        threads.append(threading.Thread(target=work))
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert history(live.url, a["id"]) == history(live.url, b["id"])


def test_worker_refuses_an_experiment_its_task_cannot_run(live: ThreadServer) -> None:
    wrong = create(
        live.url,
        cartpole_body(param_names=["a", "b", "c"], eta0=[0, 0, 0], sigma0=[1, 1, 1]),
    )
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "agent",
            "sim",
            "--server",
            live.url,
            "--experiment",
            str(wrong["id"]),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert out.returncode == EXIT_USAGE
    assert "has 3 parameters but task 'cartpole' takes θ of length 4" in out.stderr
    other = create(live.url, cartpole_body(task="my-robot"))
    with pytest.raises(Exception, match="not a simulated task"):
        task_for(loopback.get(f"{live.url}/api/experiments/{other['id']}").json())


def start_sim(url: str, eid: int, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "agent", "sim", "--server", url, "--experiment", str(eid), *extra],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.slow
def test_worker_survives_a_server_restart(tmp_path: Path) -> None:
    server = ProcessServer(tmp_path / "r.sqlite3").start()
    exp = create(server.url, cartpole_body(max_iterations=8, n_per_iteration=20))
    worker = start_sim(server.url, exp["id"], "--batch", "5")
    try:
        deadline = time.monotonic() + 30
        while loopback.get(f"{server.url}/api/experiments/{exp['id']}").json()["iteration"] < 2:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        server.kill9()
        time.sleep(1.0)
        server = ProcessServer(tmp_path / "r.sqlite3", port=server.port).start()
        assert worker.wait(60) == 0, worker.stderr.read() if worker.stderr else ""
        h = history(server.url, exp["id"])
        assert [e["iteration"] for e in h] == list(range(8))
    finally:
        worker.kill()
        server.stop()


@pytest.mark.slow
def test_ctrl_c_posts_the_batch_in_hand_and_exits(live: ThreadServer) -> None:
    exp = create(live.url, cartpole_body(max_iterations=None, n_per_iteration=40))
    # Ctrl-C once the worker holds a batch: the server's event stream says when it leased.
    with httpx.stream("GET", f"{live.url}/api/events", timeout=60) as events:
        worker = start_sim(live.url, exp["id"], "--batch", "40", "--agent", "w")
        for event in parse_sse(events.iter_lines()):
            if event.kind == "lease" and event.data.get("agent") == "w":
                break
    worker.send_signal(signal.SIGINT)
    assert worker.wait(30) == 0
    samples = loopback.get(f"{live.url}/api/experiments/{exp['id']}/samples").json()["samples"]
    # nothing it leased is left unanswered: the batch in hand was finished and posted
    assert all(s["status"] != "leased" for s in samples)
    assert loopback.get(f"{live.url}/api/experiments/{exp['id']}").json()["iteration"] >= 1


def agent_cli(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "agent", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def test_create_is_idempotent_by_name_and_sim_finds_it_by_name(live: ThreadServer) -> None:
    flags = ["--task", "cartpole", "--method", "ephe-k", "--name", "shared", "--server", live.url]
    first = agent_cli("create", *flags, "--iterations", "2", "--n", "5", "--quiet")
    second = agent_cli("create", *flags, "--iterations", "2", "--n", "5", "--quiet")
    assert first.returncode == second.returncode == 0, first.stderr
    assert first.stdout.strip() == second.stdout.strip()
    eid = int(first.stdout)
    clash = agent_cli("create", *flags[:3], "pgpe", *flags[4:])
    assert clash.returncode != 0 and "choose another --name" in clash.stderr
    done = agent_cli("sim", "--name", "shared", "--server", live.url, "--quiet")
    assert done.returncode == 0, done.stderr
    assert [h["iteration"] for h in history(live.url, eid)] == [0, 1]


def test_an_unknown_method_is_the_servers_refusal(live: ThreadServer) -> None:
    flags = ["--task", "cartpole", "--method", "sgd", "--server", live.url, "--quiet"]
    out = agent_cli("create", *flags)
    assert out.returncode == EXIT_REFUSED
    assert "the server refused the experiment" in out.stderr and "method" in out.stderr


def test_results_echo_the_identity_the_lease_gave() -> None:
    """A lease that names the sample's store and experiment gets them back with each result;
    one that does not (an older server) gets results without them."""
    from agent.sim_worker import evaluate_batch, result_items

    task = get_task("cartpole")
    experiment: Any = {"seed": 3}
    theta = [0.0] * len(task.param_names)
    named: Any = {"id": 7, "theta": theta, "iteration": 0, "index": 0, "lease_expires_at": 0.0}
    named |= {"store_id": "s-1", "experiment_id": 4}
    plain: Any = {"id": 8, "theta": theta, "iteration": 0, "index": 1, "lease_expires_at": 0.0}
    rollout = evaluate_batch(task, experiment, [named, plain], decimate=50)
    first, second = result_items([named, plain], rollout, "w")
    assert (first["store_id"], first["experiment_id"]) == ("s-1", 4)
    assert "store_id" not in second and "experiment_id" not in second
    assert {first["sample_id"], second["sample_id"]} == {7, 8}
