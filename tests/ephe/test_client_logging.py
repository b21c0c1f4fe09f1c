"""Every retry of the client is a WARNING of the logger ``ephe.client`` with its reason."""

from __future__ import annotations

import httpx
import pytest

from ephe.client import LearnerClient, RetryPolicy, ServerUnreachable


def test_each_retry_is_logged_with_its_reason(caplog: pytest.LogCaptureFixture) -> None:
    answers = iter([httpx.Response(503, json={"detail": "the store is busy"}), None, None])

    def handle(request: httpx.Request) -> httpx.Response:
        answer = next(answers)
        if answer is None:
            raise httpx.ConnectError("refused", request=request)
        return answer

    slept: list[float] = []
    client = LearnerClient(
        "http://lab:8000",
        retry=RetryPolicy(budget=1.0),
        transport=httpx.MockTransport(handle),
        sleep=slept.append,
        clock=lambda: 0.6 * len(slept),  # the budget is spent after two waits
    )
    with caplog.at_level("WARNING", logger="ephe.client"), pytest.raises(ServerUnreachable):
        client.experiment(1)
    records = [r for r in caplog.records if r.name == "ephe.client"]
    assert len(records) == len(slept) == 2
    busy, refused = records
    assert busy.levelname == "WARNING" and "the store is busy" in busy.reason  # type: ignore[attr-defined]
    assert "503" in busy.getMessage() and "http://lab:8000" in busy.getMessage()
    assert refused.reason == "ConnectError: refused"  # type: ignore[attr-defined]
    assert refused.url == "http://lab:8000"  # type: ignore[attr-defined]
