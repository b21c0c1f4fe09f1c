"""A late result (a second return of a θ whose iteration is over) is refused, kept on record,
and pooled by a reuse method's next update with the importance weight of the distribution its
θ was drawn from; the update's report stays the batch's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from server.errors import Conflict
from server.learner import ExperimentSpec, Learner, ResultIn
from server.store import Store, UpdateRow

#: history 0 and no tempering: the pool is the batch plus the late results alone
OPTIONS = {"history": 0, "min_kept": 1.0, "sigma_floor_ratio": 0.5}


class Ticks:
    """A clock that moves one second per reading."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        self.now += 1.0
        return self.now


Run = tuple[list[UpdateRow], list[list[float]], float]


def run(tmp_path: Path, late: float | None, method: str = "ephe-iw-ab-mean") -> Run:
    """Iteration 0 returns (1, 2); then, if given, ``late`` for iteration 0's better θ; then
    iterations 1 and 2 with returns (3, 4). The updates, iteration 1's θ, the late θ."""
    store = Store.open(tmp_path / f"{method}-{late}.sqlite3")
    learner = Learner(store, clock=Ticks())
    spec = ExperimentSpec(
        name="e", task="t", method=method, param_names=["a"], eta0=[0.0], sigma0=[1.0],
        n_per_iteration=2, options=dict(OPTIONS) if "-iw-" in method else {}, seed=3,
    )  # fmt: skip
    eid = learner.create_experiment(spec).row.id
    first = learner.lease(eid, 2, "x").samples
    for s, r in zip(first, (1.0, 2.0), strict=True):
        learner.post_result(s.id, ResultIn(r))
    if late is not None:
        with pytest.raises(Conflict, match="pool it in the next update"):
            learner.post_result(first[1].id, ResultIn(late, agent="slow"))
    for _ in range(2):
        for s, r in zip(learner.lease(eid, 2, "x").samples, (3.0, 4.0), strict=True):
            learner.post_result(s.id, ResultIn(r))
    history = learner.history(eid)
    thetas = [list(s.theta) for s in learner.samples(eid, 1)[1]]
    store.close()
    return history, thetas, first[1].theta[0]


def test_a_late_result_is_pooled_once_with_its_importance_weight(tmp_path: Path) -> None:
    (u0, u1, u2), thetas1, late_theta = run(tmp_path, 10.0)
    # iteration 0: only the better θ lies above the mean, σ to its floor 0.5 σ₀
    assert u0.eta == (late_theta,) and u0.sigma == (0.5,)
    eta1, sigma1 = u0.eta[0], u0.sigma[0]

    def log_n(x: float, eta: float, sigma: float) -> float:
        return -np.log(sigma) - 0.5 * ((x - eta) / sigma) ** 2

    # the pool: iteration 1's two θ (ratio 1) and the late θ from N(0, 1), truncated at √3
    theta = np.array([thetas1[0][0], thetas1[1][0], late_theta])
    ret = np.array([3.0, 4.0, 10.0])
    r = np.array([1.0, 1.0, min(np.exp(log_n(late_theta, eta1, sigma1) - log_n(late_theta, 0, 1)),
                                np.sqrt(3.0))])  # fmt: skip
    v = 2 * r / r.sum()
    # Eq. 6 in importance mass, lowered until one batch sample's mass lies above it (min_kept 1)
    above = np.array([v[ret > x].sum() for x in ret])
    baseline = min(float(v @ ret / v.sum()), float(ret[above >= 1.0].max()))
    w = np.maximum(0.0, ret - baseline) * v
    p = w / w.sum()
    assert 0.1 < v[2] < 1.9 and p[2] > 0.1  # the late sample counts, not fully
    eta2 = float(p @ theta)
    sigma2 = max(float(np.sqrt(p @ (theta - eta2) ** 2)), 0.5)
    assert u1.baseline == pytest.approx(baseline, rel=1e-12)
    assert u1.eta[0] == pytest.approx(eta2, rel=1e-12)
    assert u1.sigma[0] == pytest.approx(sigma2, rel=1e-12)
    # the report is the batch's: its two weights, the late sample's share left out
    assert u1.weights == pytest.approx(tuple(p[:2]), rel=1e-12)
    assert u1.discarded == int(np.count_nonzero(p[:2] == 0))
    assert u1.returns == (3.0, 4.0)
    assert u1.note is not None and "reused 1 samples (1 of them late results)" in u1.note
    # used in that one update only
    assert u2.note is not None and u2.note.startswith("reused 0 samples,")


def test_without_the_late_result_the_update_is_the_batchs(tmp_path: Path) -> None:
    with_late, _, _ = run(tmp_path, 10.0)
    without, _, _ = run(tmp_path, None)
    assert with_late[0].eta == without[0].eta
    assert with_late[1].eta != without[1].eta
    assert without[1].note is not None and without[1].note.startswith("reused 0 samples,")


def test_a_method_without_reuse_ignores_late_results(tmp_path: Path) -> None:
    with_late, _, _ = run(tmp_path, 10.0, "ephe-ab-mean")
    without, _, _ = run(tmp_path, None, "ephe-ab-mean")
    assert [u.eta for u in with_late] == [u.eta for u in without]
