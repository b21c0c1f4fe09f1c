"""Bad input and failures answered in JSON with a 4xx (or a 5xx that keeps the connection)."""

from __future__ import annotations

import json
import socket
import threading
from typing import Any

import httpx
import pytest

from server.deps import Service
from server.settings import Settings
from server.store.faults import StoreFull
from tests.servers import ThreadServer, experiment_body, make_server


def service_of(live: ThreadServer) -> Service:
    service: Service = live.server.config.app.state.service
    return service


def raw_exchange(port: int, requests: list[bytes]) -> list[tuple[int, dict[str, Any]]]:
    """Send the requests one after another on ONE connection; their statuses and JSON bodies."""
    answers = []
    with socket.create_connection(("127.0.0.1", port), timeout=30) as sock:
        stream = sock.makefile("rb")
        for request in requests:
            sock.sendall(request)
            status = int(stream.readline().split()[1])
            length = 0
            while (line := stream.readline()) not in (b"\r\n", b""):
                name, _, value = line.decode().partition(":")
                if name.lower() == "content-length":
                    length = int(value)
                if name.lower() == "content-type":
                    assert value.strip().startswith("application/json"), value
            answers.append((status, json.loads(stream.read(length))))
    return answers


def get(path: str) -> bytes:
    return f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n".encode()


def test_an_unhandled_error_is_a_json_500_and_the_connection_lives(
    live: ThreadServer, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue 11 (10): a text/plain 500, then the connection was reset."""

    def broken(*args: object) -> None:
        raise RuntimeError("a bug")

    from server.lifecycle import Lifecycle  # what the list route calls

    monkeypatch.setattr(Lifecycle, "page", broken)
    answers = raw_exchange(
        live.port, [get("/api/experiments"), get("/api/experiments"), get("/healthz")]
    )
    assert [s for s, _ in answers] == [500, 500, 200]
    assert "RuntimeError" in answers[0][1]["detail"]


def test_a_full_disk_is_a_507_that_says_retry(
    live: ThreadServer, client: httpx.Client, monkeypatch: pytest.MonkeyPatch
) -> None:
    def full(*args: object) -> None:
        raise StoreFull()

    monkeypatch.setattr(service_of(live).learner, "create_experiment", full)
    r = client.post("/api/experiments", json=experiment_body())
    assert r.status_code == 507
    assert "full" in r.json()["detail"]
    assert int(r.headers["retry-after"]) > 0


def lease_one(client: httpx.Client) -> dict[str, Any]:
    eid = client.post("/api/experiments", json=experiment_body()).json()["id"]
    r = client.post(f"/api/experiments/{eid}/samples", json={"agent": "a", "count": 2})
    return r.json()  # type: ignore[no-any-return]


LONE = '"\\ud800"'  # JSON text for a lone surrogate: valid JSON, no character


def post_raw(client: httpx.Client, path: str, text: str) -> httpx.Response:
    return client.post(path, content=text.encode(), headers={"Content-Type": "application/json"})


def test_lone_surrogates_are_422_wherever_text_is_stored(client: httpx.Client) -> None:
    """Issue 11 (12): a lone surrogate gave 500 (the 422 handler failed to echo it)."""
    body = json.dumps(experiment_body()).replace('"name": "test"', f'"name": {LONE}')
    r = post_raw(client, "/api/experiments", body)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == ["body", "name"]
    lease = lease_one(client)
    r = post_raw(
        client, f"/api/experiments/{lease['experiment_id']}/samples", f'{{"agent": {LONE}}}'
    )
    assert r.status_code == 422, r.text
    sid = lease["samples"][0]["id"]
    r = post_raw(client, f"/api/samples/{sid}/result", f'{{"return": 1, "metrics": {{{LONE}: 1}}}}')
    assert r.status_code == 422, r.text
    r = post_raw(
        client, f"/api/samples/{sid}/result", f'{{"return": 1, "metrics": {{"k": [{LONE}]}}}}'
    )
    assert r.status_code == 422, r.text
    assert post_raw(client, f"/api/samples/{sid}/result", '{"return": 1}').status_code == 200


def test_a_batch_with_one_bad_item_refuses_that_item_only(client: httpx.Client) -> None:
    lease = lease_one(client)
    first, second = (s["id"] for s in lease["samples"])
    body = (
        f'{{"results": [{{"sample_id": {first}, "return": 1, "metrics": {{{LONE}: 1}}}}, '
        f'{{"sample_id": {second}, "return": 2}}, {{"sample_id": "x", "return": 3}}]}}'
    )
    r = post_raw(client, "/api/results", body)
    assert r.status_code == 200, r.text
    items = r.json()["results"]
    assert [(i["sample_id"], i["status"], i["accepted"]) for i in items] == [
        (first, 422, False),
        (second, 200, True),
        (None, 422, False),
    ]
    assert "metrics" in items[0]["detail"]
    assert client.get(f"/api/samples/{second}").json()["return"] == 2.0
    assert client.get(f"/api/samples/{first}").json()["return"] is None


def test_bad_results_are_4xx(client: httpx.Client) -> None:
    sid = lease_one(client)["samples"][0]["id"]
    raw = {"content-type": "application/json"}
    for body in ('{"return": NaN}', '{"return": Infinity}', '{"return": "x"}', "{", "[]"):
        r = client.post(f"/api/samples/{sid}/result", content=body, headers=raw)
        assert r.status_code == 422, body
    nested = '{"return": 1, "metrics": {"m": ' + "[" * 100 + "]" * 100 + "}}"
    assert client.post(f"/api/samples/{sid}/result", content=nested, headers=raw).status_code == 422
    assert post_raw(client, f"/api/samples/{10**9}/result", '{"return": 1}').status_code == 404
    assert client.get("/api/experiments/999999").status_code == 404
    assert client.get("/api/experiments/abc").status_code == 422
    huge = {"rows": [[0.123456789] * 1000] * 600}  # about 6.6 MB of JSON
    big = client.post(f"/api/samples/{sid}/result", json={"return": 1.0, "trajectory": huge})
    assert big.status_code == 413
    # nothing above touched the sample
    assert client.get(f"/api/samples/{sid}").json()["status"] == "leased"


@pytest.mark.parametrize(
    "body",
    [
        '{"return": true}',
        '{"return": "1"}',
        '{"return": "1_000"}',
        '{"return": [1]}',
        '{"return": NaN}',
    ],
)
def test_no_coercion_into_numbers(client: httpx.Client, body: str) -> None:
    """Issue 11 (15): {"return": true} was taken as 1.0 and "1_000" as 1000."""
    sid = lease_one(client)["samples"][0]["id"]
    r = post_raw(client, f"/api/samples/{sid}/result", body)
    assert r.status_code == 422, r.text
    assert client.get(f"/api/samples/{sid}").json()["return"] is None


def test_no_coercion_into_counts_and_ids(client: httpx.Client) -> None:
    lease = lease_one(client)
    eid, sid = lease["experiment_id"], lease["samples"][0]["id"]
    for count in ('"1_000"', '"2"', "2.0", "true"):
        r = post_raw(
            client, f"/api/experiments/{eid}/samples", f'{{"agent": "a", "count": {count}}}'
        )
        assert r.status_code == 422, (count, r.text)
    for path in (f"/api/samples/{sid}.0", f"/api/samples/{sid}_0", f"/api/experiments/{eid}.0"):
        assert client.get(path).status_code in (404, 422), path
    assert client.get(f"/api/experiments/{eid}/history", params={"since": "1_0"}).status_code == 422
    body = experiment_body(seed=True)
    assert client.post("/api/experiments", json=body).status_code == 422
    # integers are numbers: a return of 1 is 1.0
    assert post_raw(client, f"/api/samples/{sid}/result", '{"return": 1}').status_code == 200


def test_sample_listings_come_in_pages(client: httpx.Client) -> None:
    """Issue 11 (13): a listing of 10,000 samples was one answer, ~1 GB for 8 at once."""
    eid = client.post("/api/experiments", json=experiment_body(n_per_iteration=7)).json()["id"]
    seen: list[int] = []
    after: int | None = None
    pages = 0
    while True:
        params: dict[str, int] = {"limit": 3} if after is None else {"limit": 3, "after": after}
        page = client.get(f"/api/experiments/{eid}/samples", params=params).json()
        seen += [s["index"] for s in page["samples"]]
        pages += 1
        after = page["next_after"]
        if after is None:
            break
    assert seen == list(range(7)) and pages == 3
    whole = client.get(f"/api/experiments/{eid}/samples").json()
    assert len(whole["samples"]) == 7 and whole["next_after"] is None
    assert client.get(f"/api/experiments/{eid}/samples", params={"limit": 5000}).status_code == 422


def test_a_big_body_is_parsed_off_the_event_loop(
    client: httpx.Client, live: ThreadServer, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue 11 (13): an 8 MB body held the event loop (and /healthz) for 1.6 s."""
    import server.bodies

    threads: list[str] = []
    validate = server.bodies.validate

    def recording(*args: Any) -> Any:
        threads.append(threading.current_thread().name)
        return validate(*args)

    monkeypatch.setattr(server.bodies, "validate", recording)
    sid = lease_one(client)["samples"][0]["id"]
    small = post_raw(client, f"/api/samples/{sid}/result", '{"return": 1}')
    points = ",".join(["0.5"] * 100_000)  # 0.4 MB: over the inline limit of 64 KiB
    big = client.post(
        "/api/samples/999999/result",
        content=f'{{"return": 1, "trajectory": {{"t": [{points}]}}}}'.encode(),
        headers={"Content-Type": "application/json"},
    )
    assert small.status_code == 200 and big.status_code == 404
    loop_thread = live.thread.name
    assert threads[-2] == loop_thread  # a small body: inline, no thread hop
    assert threads[-1] != loop_thread  # a big one: in a worker thread


def test_a_trajectory_that_cannot_fit_is_413_before_it_is_encoded(settings: Settings) -> None:
    server = make_server(settings, max_trajectory_bytes=20_000)
    try:
        with httpx.Client(base_url=server.url, timeout=30) as client:
            sid = lease_one(client)["samples"][0]["id"]
            trajectory = f'{{"t": [{",".join(["0"] * 10_010)}]}}'
            body = f'{{"return": 1, "trajectory": {trajectory}}}'
            r = post_raw(client, f"/api/samples/{sid}/result", body)
            assert r.status_code == 413, r.text
            assert "10012 values" in r.json()["detail"]  # counted at the door, not encoded
            item = f'{{"sample_id": {sid}, "return": 1, "trajectory": {trajectory}}}'
            answer = post_raw(client, "/api/results", f'{{"results": [{item}]}}').json()
            assert (answer["results"][0]["status"], answer["results"][0]["accepted"]) == (
                413,
                False,
            )
            assert client.get(f"/api/samples/{sid}").json()["return"] is None
    finally:
        server.stop()
