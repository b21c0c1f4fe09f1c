"""The learner called directly, on an injected clock: what each call answers, records and
publishes, with the refusals' exact reasons and the update's statistics in closed form, on
either store."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

import pytest

from server.bounds import Bounds
from server.errors import Conflict, Invalid, NotFound, TooLarge
from server.iteration import UpdateNeeded, prepare_update, return_stats
from server.learner import (
    MAX_RETRY_AFTER,
    ExperimentSpec,
    Learner,
    ResultIn,
    ResultOutcome,
)
from server.reading import AGENT_WINDOW_SECONDS
from server.store import Store
from server.strategies import get_strategy

#: what the learner answers, records and publishes holds on either store (tests/server/conftest.py)
STORES = ("sqlite", "postgresql")


class Clock:
    def __init__(self, now: float = 1000.0) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now


class Lab:
    def __init__(self, store: Store) -> None:
        self.clock = Clock()
        self.events: list[tuple[str, dict[str, Any]]] = []
        self.learner = Learner(
            store,
            clock=self.clock,
            publish=lambda kind, data: self.events.append((kind, data)),
            default_lease_seconds=30.0,
            max_trajectory_bytes=40,
        )

    def experiment(self, n: int = 3, **kw: Any) -> int:
        spec = ExperimentSpec(
            name="e", task="t", method=kw.pop("method", "ephe-ab-mean"), param_names=["a", "b"],
            eta0=[0.5, -0.5], sigma0=[1.0, 2.0], n_per_iteration=n, seed=kw.pop("seed", 3), **kw,
        )  # fmt: skip
        return self.learner.create_experiment(spec).row.id

    def kinds(self) -> list[str]:
        return [k for k, _ in self.events]


@pytest.fixture
def lab(store_location: str) -> Iterator[Lab]:
    store = Store.open(store_location)
    try:
        yield Lab(store)
    finally:
        store.close()


def test_a_new_experiment_starts_at_its_initial_distribution(lab: Lab) -> None:
    eid = lab.experiment(n=3)
    view = lab.learner.experiment(eid)
    assert (view.eta, view.sigma) == ((0.5, -0.5), (1.0, 2.0))
    assert (view.row.status, view.row.iteration, view.row.seed) == ("running", 0, 3)
    assert view.row.lease_seconds == 30.0  # the learner's default
    assert (view.progress.answered, view.progress.leased, view.progress.free) == (0, 0, 3)
    assert view.agents == ()
    assert lab.events == [("experiment", {"experiment_id": eid, "change": "created"})]
    own = lab.experiment(lease_seconds=4.0, seed=None)
    row = lab.learner.experiment(own).row
    assert row.lease_seconds == 4.0
    assert 0 <= row.seed < 2**63  # an unseeded experiment still records its seed
    with lab.learner.store.read() as r:
        assert [e.id for e in r.experiments()] == [eid, own]
        assert r.experiments("paused") == []


def test_a_spec_that_cannot_run_is_invalid_and_creates_nothing(lab: Lab) -> None:
    with pytest.raises(Invalid, match="unknown method 'nope'"):
        lab.experiment(method="nope")
    with pytest.raises(Invalid, match=r"^ephe-ab-mean: "):
        lab.learner.create_experiment(
            ExperimentSpec(
                name="e",
                task="t",
                method="ephe-ab-mean",
                param_names=["a"],
                eta0=[0.0],
                sigma0=[-1.0],
                n_per_iteration=2,
            )
        )
    with lab.learner.store.read() as r:
        assert r.experiments() == [] and lab.events == []
    with pytest.raises(NotFound, match=r"^no experiment with id 7$"):
        lab.learner.experiment(7)


def test_pause_resume_and_stop(lab: Lab) -> None:
    eid = lab.experiment()
    lab.events.clear()
    paused = lab.learner.set_status(eid, "pause")
    assert paused.row.status == "paused"
    wait = lab.learner.lease(eid, 1, "a")
    assert (wait.next, wait.retry_after, wait.samples, wait.status) == (
        "wait", MAX_RETRY_AFTER, (), "paused"
    )  # fmt: skip
    assert lab.learner.set_status(eid, "resume").row.status == "running"
    assert lab.learner.lease(eid, 1, "a").next == "work"
    assert lab.learner.set_status(eid, "stop").row.status == "finished"
    stop = lab.learner.lease(eid, 1, "a")
    assert (stop.next, stop.retry_after, stop.samples) == ("stop", None, ())
    assert (stop.experiment_id, stop.iteration, stop.status) == (eid, 0, "finished")
    assert lab.events[0] == (
        "experiment", {"experiment_id": eid, "change": "pause", "status": "paused"}
    )  # fmt: skip
    assert [d.get("status") for k, d in lab.events if k == "experiment"] == [
        "paused", "running", "finished"
    ]  # fmt: skip
    before = len(lab.events)
    assert lab.learner.set_status(eid, "stop").row.status == "finished"  # again: a no-op
    assert len(lab.events) == before
    for action, word in (("pause", "paused"), ("resume", "resumed")):
        with pytest.raises(Conflict, match=rf"^experiment {eid} is finished; it cannot be {word}$"):
            lab.learner.set_status(eid, action)  # type: ignore[arg-type]


def test_a_lease_hands_out_samples_and_announces_them(lab: Lab) -> None:
    eid = lab.experiment(n=3)
    lab.events.clear()
    lease = lab.learner.lease(eid, 2, "a")
    assert (lease.next, lease.retry_after, lease.iteration, lease.status) == (
        "work", None, 0, "running"
    )  # fmt: skip
    assert [s.idx for s in lease.samples] == [0, 1]
    assert lease.samples[0].lease_expires_at == lab.clock.now + 30.0
    assert lab.events == [
        (
            "lease",
            {"experiment_id": eid, "iteration": 0, "agent": "a",
             "sample_ids": [s.id for s in lease.samples]},
        )
    ]  # fmt: skip
    lab.learner.lease(eid, 5, "b")
    lab.clock.now += 30.0 - 0.01  # 10 ms before the first expiry: the wait is at least 50 ms
    assert lab.learner.lease(eid, 1, "c").retry_after == 0.05
    view = lab.learner.experiment(eid)
    assert (view.progress.leased, view.progress.free) == (3, 0)
    assert [(a.name, a.answered) for a in view.agents] == [("a", 0), ("b", 0)]
    lab.clock.now += AGENT_WINDOW_SECONDS  # out of the window: no longer at work
    assert lab.learner.experiment(eid).agents == ()


def test_renewals_are_refused_with_their_reason(lab: Lab) -> None:
    eid = lab.experiment(n=2)
    a, b = lab.learner.lease(eid, 2, "a").samples
    lab.learner.post_result(a.id, ResultIn(ret=1.0))
    with pytest.raises(Conflict, match=rf"^sample {a.id} is already answered$"):
        lab.learner.extend_lease(a.id, "a")
    with pytest.raises(Conflict, match=rf"^sample {b.id} is leased to 'a'$"):
        lab.learner.extend_lease(b.id, "z")
    lab.clock.now = b.lease_expires_at or 0.0  # expired exactly now: anyone may take it on
    taken = lab.learner.extend_lease(b.id, "z")
    assert taken.lease_expires_at == lab.clock.now + 30.0
    with pytest.raises(NotFound, match=r"^no sample with id 999$"):
        lab.learner.extend_lease(999, "a")
    lab.learner.post_result(b.id, ResultIn(ret=2.0))  # completes iteration 0
    late = lab.learner.lease(eid, 1, "a").samples[0]
    lab.learner.set_status(eid, "stop")
    over = f"^sample {late.id} belongs to an iteration that is over$"
    with pytest.raises(Conflict, match=over):  # the experiment is finished
        lab.learner.extend_lease(late.id, "a")


def test_a_sample_of_a_past_iteration_is_not_renewed(lab: Lab) -> None:
    eid = lab.experiment(n=2)
    a, b = lab.learner.lease(eid, 2, "a").samples
    # b's lease ran out and another agent answered it on a new lease; a completes the iteration
    lab.learner.post_result(a.id, ResultIn(ret=1.0))
    lab.learner.post_result(b.id, ResultIn(ret=1.0))
    with pytest.raises(Conflict, match="already answered"):
        lab.learner.extend_lease(b.id, "a")
    with lab.learner.store.write() as tx:  # an unanswered sample left in iteration 0
        tx.conn.execute(
            "INSERT INTO samples (experiment_id, iteration, idx, theta) VALUES (?, 0, 2, '[0,0]')",
            (eid,),
        )
        stray = tx.samples(eid, 0, after=1)[0]
    with pytest.raises(
        Conflict, match=rf"^sample {stray.id} belongs to an iteration that is over$"
    ):
        lab.learner.extend_lease(stray.id, "a")


def test_the_last_result_completes_the_iteration_with_its_statistics(lab: Lab) -> None:
    eid = lab.experiment(n=3, max_iterations=1)
    samples = lab.learner.lease(eid, 3, "a").samples
    lab.events.clear()
    outcomes = [
        lab.learner.post_result(s.id, ResultIn(ret=r))
        for s, r in zip(samples, (1.0, 2.0, 6.0), strict=True)
    ]
    assert [o.completed_iteration for o in outcomes] == [False, False, True]
    assert outcomes[2] == ResultOutcome(samples[2].id, eid, 0, 6.0, True)
    assert lab.kinds() == ["result", "result", "result", "update"]
    first = lab.events[0][1]
    assert first == {
        "experiment_id": eid, "iteration": 0, "sample_id": samples[0].id, "index": 0,
        "agent": "a", "return": 1.0, "answered": 1, "n_per_iteration": 3,
        "has_trajectory": False,
    }  # fmt: skip
    (update,) = lab.learner.history(eid)
    # mean 3, sample SD √((4 + 1 + 9) / 2) = √7, SE √7 / √3
    assert (update.mean, update.sd, update.se) == pytest.approx(
        (3.0, math.sqrt(7), math.sqrt(7 / 3))
    )
    assert update.returns == (1.0, 2.0, 6.0) and update.finished_at == lab.clock.now
    assert update.baseline == 3.0  # EPHE-AB-mean's baseline: the batch's mean (Eq. 6)
    assert lab.events[3][1]["experiment_id"] == eid and set(lab.events[3][1]) == {
        "experiment_id",
        "update",
    }
    pushed = lab.events[3][1]["update"]
    assert pushed["status"] == "finished" and pushed["returns"] == [1.0, 2.0, 6.0]
    assert "experiment_id" not in pushed
    view = lab.learner.experiment(eid)
    assert (view.row.status, view.row.iteration) == ("finished", 1)
    assert lab.learner.samples(eid, None)[1] == []  # a finished experiment draws no more
    with lab.learner.store.read() as r:
        assert [s.completed_iteration for s in r.samples(eid, 0)] == [False, False, True]


def test_the_next_iteration_is_drawn_and_the_history_reads_from_since(lab: Lab) -> None:
    eid = lab.experiment(n=2)
    for _ in range(2):
        for s in lab.learner.lease(eid, 2, "a").samples:
            lab.learner.post_result(s.id, ResultIn(ret=1.0 + s.idx))
    assert [u.iteration for u in lab.learner.history(eid)] == [0, 1]
    for s in lab.learner.lease(eid, 2, "a").samples:  # equal returns: nothing to learn
        lab.learner.post_result(s.id, ResultIn(ret=2.0))
    kept = lab.learner.history(eid, since=2)[0]
    assert kept.note is not None and kept.baseline == 2.0
    assert (kept.eta, kept.sigma) == (
        lab.learner.history(eid)[1].eta,
        lab.learner.history(eid)[1].sigma,
    )
    assert [u.iteration for u in lab.learner.history(eid, since=1)] == [1, 2]
    it, samples, flags = lab.learner.samples(eid, None)
    assert it == 3 and [s.idx for s in samples] == [0, 1] and set(flags.values()) == {False}
    it, samples, _ = lab.learner.samples(eid, 0, after=0)
    assert it == 0 and [s.idx for s in samples] == [1]
    assert lab.learner.experiment(eid).row.status == "running"


def test_a_repeat_is_answered_the_same_and_a_different_return_is_kept_aside(lab: Lab) -> None:
    eid = lab.experiment(n=2)
    a, _ = lab.learner.lease(eid, 2, "a").samples
    first = lab.learner.post_result(a.id, ResultIn(ret=1.5, agent="x"))
    lab.events.clear()
    assert lab.learner.post_result(a.id, ResultIn(ret=1.5)) == first
    assert lab.events == []  # counted once
    refused(
        Conflict,
        f"sample {a.id} already has the return 1.5 (from agent 'x'); the different return 2.5 "
        "is kept on record and not used",
        lambda: lab.learner.post_result(a.id, ResultIn(ret=2.5, agent="y", metrics={"m": 1})),
    )
    (kept,) = lab.learner.rejected(eid)
    assert (kept.sample_id, kept.ret, kept.agent, kept.received_at) == (a.id, 2.5, "y", 1000.0)
    assert "already has the return" in kept.reason
    with lab.learner.store.read() as r:  # its metrics are kept with it
        assert r.conn.execute("SELECT metrics FROM rejected_results").fetchall() == [('{"m":1}',)]
    assert lab.learner.sample(a.id)[0].ret == 1.5
    assert lab.learner.rejected(eid, limit=0) == []


def refused(kind: type[Exception], message: str, call: Callable[[], object]) -> None:
    """``call`` raises ``kind`` with exactly ``message``: what the client is told."""
    with pytest.raises(kind) as e:
        call()
    assert str(e.value) == message


def test_results_that_cannot_be_used_are_refused_with_their_reason(lab: Lab) -> None:
    eid = lab.experiment(n=2, method="ephe")  # weights raw returns: they must be > 0
    a, b = lab.learner.lease(eid, 2, "a").samples
    post = lab.learner.post_result
    refused(Invalid, "the return must be a finite number, got nan",
            lambda: post(a.id, ResultIn(ret=math.nan)))  # fmt: skip
    refused(
        Invalid,
        "method 'ephe' weights samples by their raw return, which its derivation (Jensen's "
        "inequality, Eq. 2) needs strictly positive; got 0.0. Shift the reward to be positive "
        "or use a baseline method such as 'ephe-ab-mean'",
        lambda: post(a.id, ResultIn(ret=0.0)),
    )
    refused(
        Conflict,
        f"the result names experiment {eid + 1}, but sample {a.id} belongs to experiment "
        f"{eid}; this result is kept on record and not used",
        lambda: post(a.id, ResultIn(ret=1.0, experiment_id=eid + 1)),
    )
    refused(
        Conflict,
        f"the result names store 'elsewhere', but this server's store is "
        f"{lab.learner.store.store_id!r}: it was leased from another database (a replaced or "
        "another lab's file); keep it where it came from, it is not used here",
        lambda: post(a.id, ResultIn(ret=1.0, store_id="elsewhere")),
    )
    assert len(lab.learner.rejected(eid)) == 2  # the store's refusal records nothing
    post(a.id, ResultIn(ret=1.0, store_id=lab.learner.store.store_id))
    post(b.id, ResultIn(ret=2.0))
    refused(
        Conflict,
        f"sample {a.id} belongs to iteration 0, which is over (the experiment is at iteration "
        "1); this result is kept on record and not used in this iteration's update; the reuse "
        "methods pool it in the next update",
        lambda: post(a.id, ResultIn(ret=3.0)),
    )
    c = lab.learner.lease(eid, 1, "a").samples[0]
    lab.learner.set_status(eid, "stop")
    refused(
        Conflict,
        f"experiment {eid} was stopped before sample {c.id}'s iteration completed; this result "
        "is kept on record and not used",
        lambda: post(c.id, ResultIn(ret=1.0)),
    )


def test_a_result_names_its_agent_or_the_leases(lab: Lab) -> None:
    eid = lab.experiment(n=3)
    a, b, _ = lab.learner.lease(eid, 3, "leaser").samples
    lab.learner.post_result(a.id, ResultIn(ret=1.0))
    lab.learner.post_result(b.id, ResultIn(ret=1.0, agent="poster"))
    assert [lab.learner.sample(s.id)[0].agent for s in (a, b)] == ["leaser", "poster"]
    agents = {x.name: x.answered for x in lab.learner.experiment(eid).agents}
    assert agents == {"leaser": 1, "poster": 1}


def test_a_trajectory_is_kept_up_to_its_limit_and_read_back(lab: Lab) -> None:
    eid = lab.experiment(n=2)
    a, b = lab.learner.lease(eid, 2, "a").samples
    fits = {"t": [0.0, 1.0], "x": [12.5]}  # 26 bytes as compact JSON; the limit is 40
    with pytest.raises(TooLarge, match=r"^the trajectory is 41 bytes as JSON; the limit is 40 "):
        lab.learner.post_result(a.id, ResultIn(ret=1.0, trajectory={"t": [0.0] * 7, "x": 1}))
    exactly = {"t": [0.0] * 6, "x": 1000}  # 40 bytes: accepted
    lab.learner.post_result(a.id, ResultIn(ret=1.0, trajectory=exactly, metrics={"m": 2}))
    with pytest.raises(
        NotFound, match=rf"^experiment {eid} has no trajectory for iteration 1 yet$"
    ):
        lab.learner.trajectory(eid, 1, "best")
    lab.clock.now -= 1.0  # b's better return is answered earlier: best and latest differ
    lab.learner.post_result(b.id, ResultIn(ret=5.0, trajectory=fits))
    sample, traj = lab.learner.trajectory(eid, None, "best")
    assert (sample.id, traj) == (b.id, fits)
    assert lab.learner.trajectory(eid, 0, "latest")[0].id == a.id
    assert lab.learner.sample(a.id)[1:] == ({"m": 2}, exactly)
    assert lab.events[-2][1]["has_trajectory"] is True
    other = lab.experiment(n=2)
    with pytest.raises(NotFound, match=rf"^experiment {other} has no trajectory for any iteration"):
        lab.learner.trajectory(other, None, "latest")


def test_many_results_are_judged_one_by_one(lab: Lab) -> None:
    eid = lab.experiment(n=3)
    a, b, c = lab.learner.lease(eid, 3, "a").samples
    out = lab.learner.post_results([(a.id, ResultIn(ret=1.0)), (999, ResultIn(ret=1.0)),
                                    (b.id, ResultIn(ret=2.0))])  # fmt: skip
    assert isinstance(out[0], ResultOutcome) and isinstance(out[2], ResultOutcome)
    assert isinstance(out[1], NotFound)
    assert lab.learner.experiment(eid).progress.answered == 2
    with pytest.raises(UpdateNeeded) as needed:  # c completes the iteration: compute aside
        lab.learner.post_results([(c.id, ResultIn(ret=3.0))], defer=True)
    assert needed.value.inputs.returns == (1.0, 2.0, 3.0)
    assert str(needed.value) == f"sample {c.id} completes iteration 0"
    assert lab.learner.experiment(eid).progress.answered == 2  # nothing written
    # computed aside (here with a note to tell it apart), then written with the result
    aside_at = lab.clock.now
    ready = prepare_update(get_strategy("ephe-ab-mean"), needed.value.inputs, aside_at)
    ready = replace(ready, update=replace(ready.update, note="computed aside"))
    lab.clock.now += 2.0  # the update is finished when it is written, not when computed
    (done,) = lab.learner.post_results([(c.id, ResultIn(ret=3.0))], prepared={c.id: ready})
    assert isinstance(done, ResultOutcome) and done.completed_iteration
    assert [(u.note, u.finished_at) for u in lab.learner.history(eid)] == [
        ("computed aside", aside_at + 2.0)
    ]


def test_many_results_complete_their_iteration_unless_told_to_defer(lab: Lab) -> None:
    eid = lab.experiment(n=2)
    a, b = lab.learner.lease(eid, 2, "a").samples
    out = lab.learner.post_results([(a.id, ResultIn(ret=1.0)), (b.id, ResultIn(ret=2.0))])
    assert [o.completed_iteration for o in out] == [False, True]  # type: ignore[union-attr]
    assert lab.learner.experiment(eid).row.iteration == 1


def test_an_iterations_samples_are_paged(lab: Lab) -> None:
    eid = lab.experiment(n=4)
    first = lab.learner.lease(eid, 4, "a").samples[0]
    lab.learner.post_result(first.id, ResultIn(ret=1.0, trajectory={"t": [0.0]}))
    it, page, flags = lab.learner.samples(eid, 0, after=-1, limit=2)
    assert it == 0 and [s.idx for s in page] == [0, 1]
    assert flags == {page[0].id: True, page[1].id: False}
    _, page, flags = lab.learner.samples(eid, None, after=1, limit=1)
    assert [s.idx for s in page] == [2] and list(flags) == [page[0].id]


def test_the_refused_results_are_read_latest_first_a_hundred_by_default(lab: Lab) -> None:
    eid = lab.experiment(n=2)
    a = lab.learner.lease(eid, 1, "a").samples[0]
    with lab.learner.store.write() as tx:
        for k in range(101):
            tx.reject(sample=a, agent="a", ret=float(k), reason="r", metrics=None, now=float(k))
    kept = lab.learner.rejected(eid)
    assert len(kept) == 100 and kept[0].ret == 100.0 and kept[-1].ret == 1.0


def test_a_deferred_result_that_does_not_complete_is_written_at_once(lab: Lab) -> None:
    eid = lab.experiment(n=3)
    a, b, _ = lab.learner.lease(eid, 3, "a").samples
    lab.learner.post_result(a.id, ResultIn(ret=1.0), defer=True)
    lab.learner.post_result(b.id, ResultIn(ret=1.0), defer=True)
    assert lab.learner.experiment(eid).progress.answered == 2


def test_return_stats_in_closed_form() -> None:
    assert return_stats([4.0]) == (4.0, 0.0, 0.0)  # one return: no spread
    mean, sd, se = return_stats([1.0, 3.0])
    assert (mean, sd, se) == pytest.approx((2.0, math.sqrt(2), 1.0))
    big = return_stats([1e308, 1e308, -1e308])  # a plain sum would overflow
    assert big[0] == pytest.approx(1e308 / 3) and math.isfinite(big[1])


def test_every_iterations_samples_keep_inside_the_bounds(lab: Lab) -> None:
    box = Bounds((-0.1, -0.1), (0.1, 0.1), "clip")
    eid = lab.experiment(n=4, bounds=box)  # σ = 1 and 2 around ±0.5: most draws fall outside
    for _ in range(2):
        for s in lab.learner.lease(eid, 4, "a").samples:
            assert all(-0.1 <= v <= 0.1 for v in s.theta)
            lab.learner.post_result(s.id, ResultIn(ret=1.0 + s.idx))
    assert all(-0.1 <= v <= 0.1 for s in lab.learner.samples(eid, None)[1] for v in s.theta)


def test_an_update_prepared_from_other_returns_is_not_used(lab: Lab) -> None:
    eid = lab.experiment(n=2)
    a, b = lab.learner.lease(eid, 2, "a").samples
    lab.learner.post_result(a.id, ResultIn(ret=1.0))
    with pytest.raises(UpdateNeeded) as needed:
        lab.learner.post_result(b.id, ResultIn(ret=5.0), defer=True)
    ready = prepare_update(get_strategy("ephe-ab-mean"), needed.value.inputs, lab.clock.now)
    stale = replace(
        ready,
        inputs=replace(ready.inputs, returns=(1.0, 9.0)),  # made from another return of b
        update=replace(ready.update, note="stale"),
    )
    lab.learner.post_result(b.id, ResultIn(ret=5.0), prepared={b.id: stale})
    (update,) = lab.learner.history(eid)
    assert update.note != "stale" and update.returns == (1.0, 5.0)


def test_an_experiment_finishes_after_its_last_iteration_not_before(lab: Lab) -> None:
    eid = lab.experiment(n=2, max_iterations=2)
    statuses = []
    for _ in range(2):
        for s in lab.learner.lease(eid, 2, "a").samples:
            lab.learner.post_result(s.id, ResultIn(ret=1.0 + s.idx))
        statuses.append(lab.learner.experiment(eid).row.status)
    assert statuses == ["running", "finished"]
    assert [u.iteration for u in lab.learner.history(eid)] == [0, 1]


def test_a_spec_from_a_request_body_reads_its_bounds() -> None:
    body = {
        "name": "e", "task": "t", "method": "ephe-ab-mean", "param_names": ["a"],
        "eta0": [0.0], "sigma0": [1.0],
        "bounds": {"lower": [-1.0], "upper": [None], "mode": "clip"},
    }  # fmt: skip
    spec = ExperimentSpec.from_fields(body)
    assert spec.bounds == Bounds((-1.0,), (None,), "clip")
    assert ExperimentSpec.from_fields({**body, "bounds": None}).bounds is None


def test_a_trajectory_holding_nan_is_never_stored(lab: Lab) -> None:
    """The HTTP layer refuses it first; the learner, called directly, still writes nothing."""
    eid = lab.experiment(n=2)
    a = lab.learner.lease(eid, 1, "a").samples[0]
    with pytest.raises(ValueError, match="not JSON compliant"):
        lab.learner.post_result(a.id, ResultIn(ret=1.0, trajectory={"x": [math.nan]}))
    assert lab.learner.sample(a.id)[0].ret is None
