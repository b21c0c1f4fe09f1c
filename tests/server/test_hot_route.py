"""The hot routes' fast arguments: plain requests skip FastAPI's resolution, the rest do not."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any

import httpx
import pytest
from fastapi import APIRouter, FastAPI, Path, Request, Response

from server.fields import DigitsInt
from server.hot_route import MAX_ID, HotRoute, fast_args, plain_id
from server.settings import Settings
from tests.servers import experiment_body, make_server


@pytest.mark.parametrize(
    ("text", "value"),
    [("1", 1), ("007", 7), (str(MAX_ID), MAX_ID), ("0", None), (str(MAX_ID + 1), None)]
    + [(t, None) for t in ("", " 1", "1.0", "-1", "1_000", "١", "9" * 40)],
)
def test_a_plain_id_is_what_the_routes_accept(text: str, value: int | None) -> None:
    assert plain_id(text) == value


def _app(fast_calls: list[int]) -> FastAPI:
    router = APIRouter(route_class=HotRoute)

    async def parse(request: Request) -> dict[str, Any] | None:
        n = plain_id(request.path_params["n"])
        if n is not None:
            fast_calls.append(n)
        return None if n is None else {"n": n}

    @router.post("/x/{n}")
    @fast_args(parse)
    async def endpoint(n: Annotated[DigitsInt, Path(ge=1, le=MAX_ID)]) -> Response:
        return Response(f"n={n}")

    app = FastAPI()
    app.include_router(router, prefix="/api")
    return app


async def _requests(app: FastAPI) -> list[httpx.Response]:
    transport = httpx.ASGITransport(app=app)
    async with httpx.AsyncClient(transport=transport, base_url="http://t") as client:
        return [await client.post(f"/api/x/{n}") for n in ("5", "0", "1.0")]


def test_plain_requests_take_the_fast_arguments_and_others_fastapis() -> None:
    calls: list[int] = []
    plain, zero, decimal = asyncio.run(_requests(_app(calls)))
    assert plain.text == "n=5"
    assert zero.status_code == 422  # not plain: FastAPI judged it
    assert zero.json()["detail"][0]["loc"] == ["path", "n"]
    assert decimal.status_code == 422
    assert calls == [5]
    paths = _app([]).openapi()["paths"]  # documented from the signature, as before
    assert paths["/api/x/{n}"]["post"]["parameters"][0]["name"] == "n"


def test_the_hot_routes_still_need_the_token(settings: Settings) -> None:
    token = "a-token-of-some-length-0123456789"
    server = make_server(settings, token=token)
    good = {"Authorization": f"Bearer {token}"}
    try:
        with httpx.Client(base_url=server.url, timeout=10) as c:
            exp = c.post("/api/experiments", json=experiment_body(), headers=good).json()["id"]
            hot = [
                (f"/api/experiments/{exp}/samples", {"agent": "w"}),
                ("/api/samples/1/result", {"return": 1.0}),
                ("/api/results", {"results": [{"sample_id": 1, "return": 1.0}]}),
            ]
            for path, body in hot:
                assert c.post(path, json=body).status_code == 401, path
            progress = c.get(f"/api/experiments/{exp}", headers=good).json()["progress"]
            assert progress == {"answered": 0, "leased": 0, "free": 4}
            for path, body in hot:
                assert c.post(path, json=body, headers=good).status_code == 200, path
    finally:
        server.stop()
