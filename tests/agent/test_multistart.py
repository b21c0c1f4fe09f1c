"""Multi-start evaluation: the experiment's episodes_per_theta, honoured by the sim worker."""

from __future__ import annotations

from typing import Any

import numpy as np

from agent import multistart
from agent.seeding import episode_seeds, multistart_seeds
from agent.sim_worker import run_worker
from agent.tasks import get_task
from agent.tasks.approach import start_index
from ephe.client import LearnerClient
from tests import loopback
from tests.servers import ThreadServer


def _body(task_id: str, **overrides: Any) -> dict[str, Any]:
    task = get_task(task_id)
    body: dict[str, Any] = dict(task.defaults.experiment_body("ephe-ab-mean"))
    body.update({"n_per_iteration": 3, "max_iterations": 1, "seed": 5, **overrides})
    return body


def test_one_episode_per_theta_is_the_single_episode_protocol() -> None:
    indices = np.arange(7)
    np.testing.assert_array_equal(
        multistart_seeds(3, 2, indices, 1)[:, 0], episode_seeds(3, 2, indices)
    )
    task = get_task("approach")
    np.testing.assert_array_equal(multistart.episode_numbers(task, indices, 1)[:, 0], indices)


def test_the_jth_episode_starts_from_schedule_entry_j_mod_n_starts() -> None:
    task = get_task("approach")
    episodes = multistart.episode_numbers(task, np.array([0, 13]), 6)
    assert start_index(episodes).tolist() == [[0, 1, 2, 3, 0, 1]] * 2
    seeds = multistart_seeds(1, 0, np.array([0, 13]), 6)
    assert len({int(s) for s in seeds.ravel()}) == 12  # every episode its own stream


def test_the_worker_posts_the_mean_and_the_episode_returns(live: ThreadServer) -> None:
    body = _body("cartpole", episodes_per_theta=3)
    r = loopback.post(f"{live.url}/api/experiments", json=body, timeout=10)
    assert r.status_code == 201, r.text
    exp = r.json()
    assert exp["episodes_per_theta"] == 3
    with LearnerClient(live.url) as client:
        stats = run_worker(client, exp["id"], agent="w")
    assert stats.posted == 3 and stats.episodes == 9
    samples = loopback.get(
        f"{live.url}/api/experiments/{exp['id']}/samples", params={"iteration": 0}
    ).json()["samples"]
    task = get_task("cartpole")
    thetas = np.array([s["theta"] for s in samples])
    seeds = multistart_seeds(exp["seed"], 0, np.arange(3), 3)
    each = task.evaluate_seeded(np.repeat(thetas, 3, axis=0), seeds.ravel()).returns
    expected = each.reshape(3, 3)
    assert [s["return"] for s in samples] == expected.mean(axis=1).tolist()
    detail = loopback.get(f"{live.url}/api/samples/{samples[1]['id']}").json()
    assert detail["metrics"]["episode_returns"] == expected[1].tolist()


def test_episodes_per_theta_defaults_to_one_and_refuses_zero(live: ThreadServer) -> None:
    r = loopback.post(f"{live.url}/api/experiments", json=_body("cartpole"), timeout=10)
    assert r.json()["episodes_per_theta"] == 1
    bad = loopback.post(
        f"{live.url}/api/experiments", json=_body("cartpole", episodes_per_theta=0), timeout=10
    )
    assert bad.status_code == 422 and "episodes_per_theta" in bad.text
