"""An experiment spec's refusals word for word (mismatched η₀/σ₀ lengths, bad options), and
the words a sample's status is exported and served as, at the lease's expiry edge."""

from __future__ import annotations

from contextlib import closing
from dataclasses import replace
from pathlib import Path

import pytest

from server.errors import Invalid
from server.records import ExperimentSpec, sample_status
from server.store import Store
from server.strategies import get_strategy
from tests.server.test_learner import Lab


def spec(**changes: object) -> ExperimentSpec:
    base = ExperimentSpec(
        name="e", task="t", method="ephe-ab-mean", param_names=["a", "b"], eta0=[0.0, 0.0],
        sigma0=[1.0, 1.0], n_per_iteration=4,
    )  # fmt: skip
    return replace(base, **changes)  # type: ignore[arg-type]


@pytest.mark.parametrize(("eta0", "sigma0"), [([0.0], [1.0, 1.0]), ([0.0, 0.0], [1.0])])
def test_one_eta0_or_sigma0_of_the_wrong_length_is_refused(
    eta0: list[float], sigma0: list[float]
) -> None:
    with pytest.raises(Invalid) as refused:
        spec(eta0=eta0, sigma0=sigma0).method_options(get_strategy("ephe-ab-mean"))
    assert str(refused.value) == (
        f"eta0 and sigma0 need one value per parameter (2 names), got {len(eta0)} and {len(sigma0)}"
    )


def test_options_the_method_refuses_are_named_with_the_method() -> None:
    with pytest.raises(Invalid) as refused:
        spec(options={"no_such_option": 1}).method_options(get_strategy("ephe-ab-mean"))
    assert str(refused.value).startswith("options for ephe-ab-mean: ")


def test_a_samples_status_is_answered_leased_or_free_at_the_expiry_edge(tmp_path: Path) -> None:
    with closing(Store.open(tmp_path / "s.sqlite3")) as store:
        lab = Lab(store)
        s = lab.learner.lease(lab.experiment(n=3), 1, "a").samples[0]
    now = s.lease_expires_at
    assert now is not None
    assert sample_status(s, now - 1e-3) == "leased"
    assert sample_status(s, now) == "free"  # a lease expires at its time
    assert sample_status(replace(s, lease_expires_at=None), 0.0) == "free"
    assert sample_status(replace(s, ret=1.0), now - 1e-3) == "answered"
