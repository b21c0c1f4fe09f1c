"""What a lease that hands out nothing says: the experiment and iteration it is about and the
experiment's status, for a paused experiment and for one whose samples are all out; and when
each agent at work was last seen."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import closing
from pathlib import Path

import pytest

from server.learner import MAX_RETRY_AFTER, ResultIn
from server.store import Store
from tests.server.test_learner import Lab


@pytest.fixture
def lab(tmp_path: Path) -> Iterator[Lab]:
    with closing(Store.open(tmp_path / "s.sqlite3")) as store:
        yield Lab(store)


def test_a_paused_experiments_wait_names_the_experiment_and_its_iteration(lab: Lab) -> None:
    eid = lab.experiment(n=2)
    for s, ret in zip(lab.learner.lease(eid, 2, "a").samples, (1.0, 2.0), strict=True):
        lab.learner.post_result(s.id, ResultIn(ret=ret))  # iteration 0 done: now at 1
    lab.learner.set_status(eid, "pause")
    wait = lab.learner.lease(eid, 1, "a")
    assert (wait.experiment_id, wait.iteration, wait.status) == (eid, 1, "paused")
    assert (wait.next, wait.retry_after) == ("wait", MAX_RETRY_AFTER)


def test_a_wait_while_every_sample_is_out_names_the_experiment_and_its_iteration(
    lab: Lab,
) -> None:
    eid = lab.experiment(n=2)
    lab.learner.lease(eid, 2, "a")
    wait = lab.learner.lease(eid, 1, "b")
    assert (wait.experiment_id, wait.iteration, wait.status) == (eid, 0, "running")
    assert wait.next == "wait" and wait.samples == ()
    assert wait.retry_after == min(MAX_RETRY_AFTER, 30.0)  # the leases expire in 30 s


def test_an_agent_at_work_is_seen_at_its_last_lease(lab: Lab) -> None:
    eid = lab.experiment(n=3)
    lab.learner.lease(eid, 1, "a")
    lab.clock.now += 7.0
    lab.learner.lease(eid, 1, "b")
    seen = {a.name: a.last_seen for a in lab.learner.experiment(eid).agents}
    assert seen == {"a": lab.clock.now - 7.0, "b": lab.clock.now}
