"""The shared contract: the paper's settings per task and the experiment body."""

from __future__ import annotations

import pytest

from ephe.contract import GRADIENT_METHODS, TASK_DEFAULTS, TASK_IDS, experiment_body, task_defaults


def test_the_tasks_are_the_papers_in_its_order() -> None:
    assert TASK_IDS == ("pendulum", "cartpole", "balancer", "balancer-hw", "approach")
    assert all(TASK_DEFAULTS[t].task == t for t in TASK_IDS)


def test_an_unknown_task_is_named_with_the_known_ones() -> None:
    with pytest.raises(KeyError, match="known tasks: pendulum, cartpole"):
        task_defaults("walker")


def test_gradient_methods_start_narrow_and_em_methods_wide() -> None:
    cart = task_defaults("cartpole")
    assert {"pgpe", "nes"} == GRADIENT_METHODS
    assert cart.experiment_body("pgpe")["sigma0"] == [5.0] * 4
    assert cart.experiment_body("ephe-ab-mean")["sigma0"] == [35.0] * 4
    # the normalized gradient methods start wide, as measured in docs/methods.md
    assert cart.experiment_body("sys-pgpe")["sigma0"] == [35.0] * 4
    assert cart.experiment_body("snes")["sigma0"] == [35.0] * 4


def test_the_body_takes_overrides_and_copies_the_options() -> None:
    hw = task_defaults("balancer-hw")
    body = hw.experiment_body("pgpe", name="x", max_iterations=3, n_per_iteration=4, seed=7)
    assert body == {
        "name": "x",
        "task": "balancer-hw",
        "method": "pgpe",
        "param_names": ["k_phi", "k_phi_dot", "k_vartheta_dot", "omega", "beta"],
        "eta0": [0.0] * 5,
        "sigma0": [100.0, 200.0, 20.0, 20.0, 20.0],
        "n_per_iteration": 4,
        "options": {"alpha_eta": 5e-6, "alpha_sigma": 3e-5},
        "max_iterations": 3,
        "seed": 7,
    }
    body["options"]["alpha_eta"] = 1.0
    assert hw.method_options["pgpe"]["alpha_eta"] == 5e-6


def test_optional_fields_are_left_out_unless_given() -> None:
    base = {
        "name": "n",
        "task": "t",
        "method": "ephe",
        "param_names": ["a"],
        "eta0": [0],
        "sigma0": [1],
        "n_per_iteration": 2,
    }
    assert set(experiment_body(**base)) == {*base, "options", "max_iterations"}  # type: ignore[arg-type]
    full = experiment_body(
        **base,  # type: ignore[arg-type]
        bounds={"lower": [None], "upper": [1.0], "mode": "clip"},
        lease_seconds=5,
        episodes_per_theta=4,
    )
    assert full["bounds"] == {"lower": [None], "upper": [1.0], "mode": "clip"}
    assert (full["lease_seconds"], full["episodes_per_theta"]) == (5.0, 4)


def test_shapes_that_do_not_fit_are_refused() -> None:
    from dataclasses import replace

    with pytest.raises(ValueError, match="need 4 values each"):
        replace(task_defaults("cartpole"), eta0=(0.0,) * 3)
