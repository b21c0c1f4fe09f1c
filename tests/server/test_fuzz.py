"""Schemathesis against the service's own OpenAPI spec, over real HTTP: bad input is never a 5xx.

The fuzzer generates valid and invalid requests for every operation from the schema FastAPI
publishes at /openapi.json and checks every answer: no server error, status codes and bodies as
documented, invalid data rejected. One check is left out: "schema-valid data is accepted". JSON
Schema cannot say that eta0, sigma0 and param_names have one length, or that a method's options
fit it, so the fuzzer generates schema-valid experiments that the service rightly refuses with a
422 that says why. The server has a token, so the fuzzer also checks that a request with a
missing or wrong one is refused (its failure throttle is opened wide: the fuzzer sends many).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.specs.openapi.checks import positive_data_acceptance

from server.settings import Settings
from tests import loopback
from tests.servers import ThreadServer, experiment_body

TOKEN = "fuzz-token-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture(scope="module")
def fuzz_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ThreadServer]:
    db = Path(tmp_path_factory.mktemp("fuzz")) / "fuzz.sqlite3"
    settings = Settings(db_path=db, token=TOKEN, auth_failure_burst=10**9)
    server = ThreadServer(settings).start()
    # Some real resources, so generated ids sometimes hit: experiments 1 and 2, samples 1..8.
    for method in ("ephe-ab-mean", "ephe"):
        loopback.post(
            f"{server.url}/api/experiments",
            json=experiment_body(method=method),
            headers=AUTH,
            timeout=10,
        ).raise_for_status()
    try:
        yield server
    finally:
        server.stop()


def operations(url: str) -> list[Any]:
    schema = schemathesis.openapi.from_url(f"{url}/openapi.json")
    ops = [result.ok() for result in schema.get_all_operations()]
    # The event stream never ends by design; its parameters are checked in test_http_contract.
    return [op for op in ops if op.path != "/api/events"]


@pytest.mark.slow
def test_every_operation_answers_bad_input_with_a_4xx(fuzz_server: ThreadServer) -> None:
    ops = operations(fuzz_server.url)
    assert len(ops) >= 15
    for op in ops:

        @given(case=op.as_strategy())
        @settings(
            max_examples=int(os.environ.get("EPHE_FUZZ_EXAMPLES", "60")),
            deadline=None,
            database=None,
            suppress_health_check=list(HealthCheck),
        )
        def check(case: Any) -> None:
            case.call_and_validate(
                base_url=fuzz_server.url, headers=AUTH, excluded_checks=[positive_data_acceptance]
            )

        check()
