"""The hot routes' fast path: plain requests skip Starlette's stack, the rest take it whole."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from dataclasses import replace
from typing import Any

import httpx
import pytest

from server.app import create_app
from server.bodies import OFFLOOP_BYTES
from server.fast_path import LearnerApp
from server.settings import Settings
from server.store.faults import StoreFault
from tests.servers import experiment_body

Client = httpx.AsyncClient


def _scope(path: str = "/api/results", **changes: Any) -> dict[str, Any]:
    headers = {b"host": b"127.0.0.1:8000", b"content-type": b"application/json"}
    headers[b"content-length"] = b"20"
    headers.update(changes.pop("headers", {}))
    scope = {"type": "http", "method": "POST", "path": path, "root_path": ""}
    scope["headers"] = [(k, v) for k, v in headers.items() if v is not None]
    return {**scope, **changes}


@pytest.mark.parametrize(
    "path", ["/api/results", "/api/samples/12/result", "/api/experiments/3/samples"]
)
def test_a_plain_post_to_a_hot_route_takes_the_fast_path(path: str, settings: Settings) -> None:
    app = create_app(settings)
    assert app.hot_path is not None
    assert app.hot_path.find(_scope(path)) is not None


@pytest.mark.parametrize(
    "scope",
    [
        _scope(method="GET"),
        _scope("/api/results/"),
        _scope("/api/experiments/3/trajectory"),
        _scope(root_path="/lab"),
        _scope(headers={b"host": b"evil.example"}),
        _scope(headers={b"origin": b"http://evil.example"}),
        _scope(headers={b"content-type": b"text/plain"}),
        _scope(headers={b"content-length": None}),
        _scope(headers={b"content-length": b"+20"}),
        _scope(headers={b"content-length": str(OFFLOOP_BYTES + 1).encode()}),
        _scope(headers={b"transfer-encoding": b"chunked"}),
    ],
)
def test_anything_unusual_goes_through_fastapi(scope: dict[str, Any], settings: Settings) -> None:
    app = create_app(settings)
    assert app.hot_path is not None
    assert app.hot_path.find(scope) is None


Scenario = Callable[[LearnerApp, Client], Awaitable[None]]


def _run(settings: Settings, scenario: Scenario) -> int:
    """Run ``scenario`` against the app in-process; how many requests took Starlette's stack."""
    app = create_app(settings)
    stack_calls = 0
    build = app.build_middleware_stack

    def counted() -> Any:
        inner = build()

        async def stack(scope: Any, receive: Any, send: Any) -> None:
            nonlocal stack_calls
            stack_calls += scope["type"] == "http"
            await inner(scope, receive, send)

        return stack

    app.build_middleware_stack = counted  # type: ignore[method-assign]

    async def main() -> None:
        async with app.router.lifespan_context(app):
            transport = httpx.ASGITransport(app=app)
            async with Client(transport=transport, base_url="http://127.0.0.1") as client:
                await scenario(app, client)

    asyncio.run(main())
    return stack_calls


def test_leases_and_results_are_answered_as_before_without_the_stack(settings: Settings) -> None:
    async def scenario(app: LearnerApp, c: Client) -> None:
        exp = (await c.post("/api/experiments", json=experiment_body())).json()["id"]
        lease = await c.post(f"/api/experiments/{exp}/samples", json={"count": 2, "agent": "a"})
        assert lease.status_code == 200
        first, second = lease.json()["samples"]
        one = await c.post(f"/api/samples/{first['id']}/result", json={"return": 1.5})
        assert one.json()["accepted"] and one.json()["return"] == 1.5
        many = await c.post(
            "/api/results", json={"results": [{"sample_id": second["id"], "return": 2.0}]}
        )
        assert many.json()["results"][0]["status"] == 200
        unknown = await c.post("/api/samples/999/result", json={"return": 1.0})
        assert unknown.status_code == 404 and "999" in unknown.json()["detail"]

    assert _run(settings, scenario) == 1  # the experiment's creation alone


def test_refused_bodies_are_fastapis_own_answers(settings: Settings) -> None:
    async def scenario(app: LearnerApp, c: Client) -> None:
        missing = await c.post("/api/samples/1/result", json={"agent": "a"})
        assert missing.status_code == 422
        assert missing.json()["detail"][0]["loc"] == ["body", "return"]
        broken = await c.post(
            "/api/results", content=b"{not json", headers={"content-type": "application/json"}
        )
        assert broken.status_code == 422 and broken.json()["detail"][0]["type"] == "json_invalid"

    assert _run(settings, scenario) == 2


def test_a_wrong_token_is_refused_by_fastapi_and_a_right_one_is_fast(settings: Settings) -> None:
    token = "a-token-of-some-length-0123456789"

    async def scenario(app: LearnerApp, c: Client) -> None:
        good = {"Authorization": f"Bearer {token}"}
        exp = (await c.post("/api/experiments", json=experiment_body(), headers=good)).json()
        wrong = await c.post(
            f"/api/experiments/{exp['id']}/samples", json={"agent": "a"}, headers={}
        )
        assert wrong.status_code == 401 and wrong.headers["www-authenticate"] == "Bearer"
        right = await c.post(
            f"/api/experiments/{exp['id']}/samples", json={"agent": "a"}, headers=good
        )
        assert right.status_code == 200 and len(right.json()["samples"]) == 1

    assert _run(replace(settings, token=token), scenario) == 2  # the creation, the 401


@pytest.mark.parametrize(
    ("fault", "status"), [(StoreFault("the commit failed"), 503), (RuntimeError("bug"), 500)]
)
def test_a_failure_under_the_fast_path_is_answered_as_by_the_stack(
    settings: Settings, fault: Exception, status: int
) -> None:
    async def scenario(app: LearnerApp, c: Client) -> None:
        exp = (await c.post("/api/experiments", json=experiment_body())).json()["id"]
        service = app.state.service

        def failing(*args: Any, **kwargs: Any) -> Any:
            raise fault

        service.learner.lease = failing
        answer = await c.post(f"/api/experiments/{exp}/samples", json={"agent": "a"})
        assert answer.status_code == status
        assert answer.headers["content-type"] == "application/json"
        if status == 503:
            assert answer.json() == {"detail": "the commit failed"}
            assert answer.headers["retry-after"] == "5"
        else:
            assert "RuntimeError" in answer.json()["detail"]

    assert _run(settings, scenario) == 1
