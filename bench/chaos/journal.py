"""Wrong-journal campaign: bridge journals from another store or experiment, replayed.

A learner runs on loopback. The campaign answers part of two experiments' samples, then writes
bridge journals (agent/bridge/journal.py) with three kinds of pending episodes and replays them
with the bridge's own replay (agent/bridge/replay.py):

* **right**: a sample's own experiment and store: must be accepted;
* **other experiment**: a sample of experiment B journaled as experiment A's (the issue's
  case): must not be accepted;
* **replaced store**: the journal of a database that was replaced by an empty one, replayed
  against the new one, whose sample ids start again at 1: must not be accepted.

Counts: ``requests`` episodes replayed; ``faults`` wrong ones; ``errors`` wrong ones the
learner accepted, plus right ones it did not; ``lost`` right ones acknowledged in the journal
that the learner does not have; ``recover_s`` none (nothing to recover from).
"""

from __future__ import annotations

import random
import time
import uuid
from pathlib import Path
from typing import Any

import httpx

from agent.bridge.journal import ACCEPTED, FINISHED, Journal
from agent.bridge.replay import replay, server_store
from bench.chaos.report import Campaign
from bench.chaos.server_process import Served
from ephe.client import LearnerClient
from ephe.contract import LeasedSample

N = 10
SEED = 5


def _experiment(client: LearnerClient, name: str) -> int:
    from agent.tasks import get_task

    task = get_task("cartpole")
    body = task.defaults.experiment_body("ephe-ab-mean", name=name, n_per_iteration=N, seed=SEED)
    return int(client.create_experiment(body)["id"])


def _lease(client: LearnerClient, eid: int) -> list[LeasedSample]:
    return client.lease(eid, N, "chaos-journal")["samples"]


def _record(
    sample: LeasedSample, experiment_id: int, store_id: str | None, ret: float
) -> dict[str, Any]:
    return {
        "key": uuid.uuid4().hex,
        "status": FINISHED,
        "experiment_id": experiment_id,
        "store_id": store_id if store_id is not None else sample.get("store_id"),
        "sample_id": int(sample["id"]),
        "theta": list(sample["theta"]),
        "agent": "chaos-journal",
        "return": ret,
        "metrics": {},
        "trajectory": None,
    }


def _accepted(http: httpx.Client, record: dict[str, Any]) -> bool:
    s = http.get(f"/api/samples/{record['sample_id']}").json()
    return bool(s.get("status") == "answered" and s.get("return") == record["return"])


def _replay(url: str, journal: Journal) -> int:
    with LearnerClient(url) as client:
        return replay(journal, client, "chaos-journal", lambda text: None, server_store(client))


def _first_store(workdir: Path, rng: random.Random) -> tuple[list[dict[str, Any]], int, int]:
    """A journal of right and other-experiment episodes against one store; its counts."""
    served = Served(workdir / "first.sqlite3")
    served.start()
    try:
        with LearnerClient(served.url) as client:
            a, b = _experiment(client, "chaos journal A"), _experiment(client, "chaos journal B")
            leased_a, leased_b = _lease(client, a), _lease(client, b)
        journal = Journal(workdir / "first.jsonl")
        right = [_record(s, a, None, rng.uniform(0, 100)) for s in leased_a[: N // 2]]
        wrong = [_record(s, a, None, rng.uniform(0, 100)) for s in leased_b[: N // 2]]
        for r in rng.sample(right + wrong, len(right + wrong)):
            journal.episode(r)
        _replay(served.url, journal)
        acked = {
            r["key"] for r in journal.records() if r["kind"] == "ack" and r["outcome"] == ACCEPTED
        }
        with httpx.Client(base_url=served.url, timeout=10) as http:
            errors = sum(_accepted(http, r) for r in wrong)
            errors += sum(not _accepted(http, r) for r in right)
            lost = sum(r["key"] in acked and not _accepted(http, r) for r in right)
    finally:
        served.stop()
    return right + wrong, errors, lost


def _replaced_store(workdir: Path, rng: random.Random) -> tuple[list[dict[str, Any]], int]:
    """A journal left from a store that was replaced by an empty one, replayed on the new one."""
    old = Served(workdir / "old.sqlite3")
    old.start()
    try:
        with LearnerClient(old.url) as client:
            eid = _experiment(client, "chaos journal old")
            store = server_store(client)
            journal = Journal(workdir / "old.jsonl")
            stale = [_record(s, eid, store, rng.uniform(0, 100)) for s in _lease(client, eid)]
    finally:
        old.stop()
    for r in stale:
        journal.episode(r)
    new = Served(workdir / "new.sqlite3", port=old.port)  # the lab's address, an empty store
    new.start()
    try:
        with LearnerClient(new.url) as client:
            # the same experiment made again: its ids (and, same seed, its θ) are the old ones
            _experiment(client, "chaos journal old")
        _replay(new.url, journal)
        with httpx.Client(base_url=new.url, timeout=10) as http:
            errors = sum(_accepted(http, r) for r in stale)
    finally:
        new.stop()
    return stale, errors


def run(budget_s: float, workdir: Path) -> Campaign:
    rng = random.Random(SEED)
    t0 = time.monotonic()
    first, errors, lost = _first_store(workdir, rng)
    stale, stale_errors = _replaced_store(workdir, rng)
    wrong = len(first) // 2 + len(stale)
    note = (
        f"{len(first) // 2} right, {len(first) // 2} of another experiment, {len(stale)} of a "
        f"replaced store; {stale_errors} of the replaced store accepted"
        + ("" if stale_errors == 0 else " (the learner has no store id to refuse them by)")
        + f"; {time.monotonic() - t0:.0f} s"
    )
    return Campaign(
        "journal", len(first) + len(stale), wrong, errors + stale_errors, lost, None, note
    )
