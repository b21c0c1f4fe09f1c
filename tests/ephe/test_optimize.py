"""ephe.client.optimize: the learner on a Python function, against a concave quadratic's
closed-form maximum, over real HTTP on loopback."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from ephe.client import LearnerClient, ServerError, ServerExtraMissing, optimize
from ephe.client import local_server as local_server_module
from ephe.contract import DEFAULT_METHOD
from tests.servers import ROOT, ThreadServer

#: f(θ) = 3 − Σ_i w_i (θ_i − c_i)²: maximum 3 at θ = c
CENTRE = np.array([1.5, -2.0, 0.5])
WEIGHTS = np.array([1.0, 2.0, 0.5])


def quadratic(theta: list[float]) -> float:
    d = np.asarray(theta) - CENTRE
    return float(3.0 - WEIGHTS @ (d * d))


def quadratic_batch(thetas: list[list[float]]) -> Sequence[float]:
    d = np.asarray(thetas) - CENTRE
    return list(3.0 - (d * d) @ WEIGHTS)


def test_the_quadratics_maximum_is_found(live: ThreadServer) -> None:
    result = optimize(
        quadratic, [0.0, 0.0, 0.0], [1.0, 1.0, 1.0], iterations=20, seed=3, server=live.url
    )
    np.testing.assert_allclose(result.eta, CENTRE, atol=0.05)
    np.testing.assert_allclose(result.best_theta, CENTRE, atol=0.1)
    assert 3.0 - 1e-2 < result.best_return <= 3.0
    assert result.best_return == pytest.approx(quadratic(list(result.best_theta)), abs=0.0)
    assert result.iterations == len(result.history) == 20
    assert result.evaluations == 20 * 20
    assert result.server == live.url
    # the record is on the server, as for any agent's experiment
    with LearnerClient(live.url) as client:
        experiment = client.experiment(result.experiment_id)
    assert experiment["status"] == "finished"
    assert experiment["method"] == DEFAULT_METHOD
    assert tuple(experiment["eta"]) == result.eta
    assert list(result.history[-1]["eta"]) == list(result.eta)


def test_a_batch_function_gives_the_same_run(live: ThreadServer) -> None:
    one = optimize(quadratic, [0.0] * 3, [1.0] * 3, iterations=4, seed=9, server=live.url)
    many = optimize(
        quadratic_batch, [0.0] * 3, [1.0] * 3, iterations=4, seed=9, server=live.url, batch=True
    )
    assert many.experiment_id != one.experiment_id
    np.testing.assert_allclose(many.eta, one.eta, rtol=1e-12)
    np.testing.assert_allclose(many.sigma, one.sigma, rtol=1e-12)


def test_a_non_finite_value_is_refused_before_it_is_posted(live: ThreadServer) -> None:
    with pytest.raises(ValueError, match=r"f returned nan at θ = \["):
        optimize(lambda theta: float("nan"), [0.0], [1.0], iterations=2, server=live.url)
    with pytest.raises(ValueError, match="need one each"):
        optimize(quadratic, [0.0, 0.0], [1.0], server=live.url)


def test_what_the_learner_refuses_is_a_server_error(live: ThreadServer) -> None:
    with pytest.raises(ServerError) as refused:
        optimize(quadratic, [0.0] * 3, [1.0] * 3, method="no-such-method", server=live.url)
    assert refused.value.status == 422


def test_without_a_server_it_runs_a_learner_of_its_own(tmp_path: Path) -> None:
    db = tmp_path / "kept.sqlite3"
    result = optimize(quadratic, [0.0] * 3, [1.0] * 3, iterations=3, seed=1, db=db)
    assert result.server is None
    assert result.iterations == 3 and result.evaluations == 60
    assert db.exists()  # kept where asked; the learner itself is gone


def test_without_the_server_extra_the_error_says_what_to_install(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(local_server_module, "missing_modules", lambda: ["fastapi"])
    with pytest.raises(ServerExtraMissing, match=r"pip install 'ephe-lab\[server\]'"):
        optimize(quadratic, [0.0], [1.0])


def test_the_docs_example_runs(capsys: pytest.CaptureFixture[str]) -> None:
    page = (ROOT / "docs" / "api.md").read_text()
    section = page.split("## Optimize a Python function", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    exec(compile(code, "docs/api.md", "exec"), {})
    printed = capsys.readouterr().out
    eta = [float(v) for v in printed.split(")")[0].strip("( ").split(",")]
    np.testing.assert_allclose(eta, CENTRE, atol=0.05)
