"""Every retry of the client is a WARNING of the logger ``ephe.client`` with its reason."""

from __future__ import annotations

import httpx
import pytest

from ephe.client import Backoff, EventStream, LearnerClient, RetryPolicy, ServerUnreachable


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


def test_an_event_stream_outage_is_one_warning_however_many_attempts_it_takes(
    caplog: pytest.LogCaptureFixture,
) -> None:
    answers = iter(["refused", "refused", "refused", "open", "refused"])

    def handle(request: httpx.Request) -> httpx.Response:
        if next(answers) == "refused":
            raise httpx.ConnectError("refused", request=request)
        return httpx.Response(200, content=b": keep-alive\n\n")  # opens, then the server closes

    downs: list[str] = []

    def on_down(reason: str, delay: float) -> None:
        downs.append(reason)
        if len(downs) == 5:  # the fifth break ends the test instead of a sixth answer
            stream.stop()

    stream = EventStream(
        "http://lab:8000",
        on_open=lambda: None,
        on_event=lambda event: None,
        on_down=on_down,
        backoff=Backoff(first=0.001, cap=0.001),
        transport=httpx.MockTransport(handle),
    )
    with caplog.at_level("INFO", logger="ephe.client"):
        stream.run()
    records = [(r.levelname, r.getMessage()) for r in caplog.records if r.name == "ephe.client"]
    levels = [level for level, _ in records]
    # three refusals: one warning, two notes; the link back: a note; its close and the
    # refusal after it: a new outage, a new warning
    assert levels == ["WARNING", "INFO", "INFO", "INFO", "WARNING", "INFO"], records
    assert "is back after" in records[3][1]
    assert downs[3] == "the server closed the event stream"
