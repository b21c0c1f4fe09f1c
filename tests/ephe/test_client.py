"""The one client over real HTTP on loopback: every route, its errors, and what it repeats."""

from __future__ import annotations

import json
import socket
import threading
from collections.abc import Iterator

import pytest

from ephe.client import LearnerClient, RetryPolicy, ServerError, ServerUnreachable
from ephe.contract import ResultItem, experiment_body
from tests.servers import ThreadServer


def body(**changes: object) -> object:
    base = experiment_body(
        name="c",
        task="quadratic",
        method="ephe-ab-mean",
        param_names=["a", "b"],
        eta0=[0.0, 0.0],
        sigma0=[1.0, 1.0],
        n_per_iteration=4,
        seed=7,
    )
    return {**base, **changes}


@pytest.fixture
def api(live: ThreadServer) -> Iterator[LearnerClient]:
    with LearnerClient(live.url, retry=RetryPolicy(budget=0.0)) as c:
        yield c


def test_an_iteration_through_every_route(api: LearnerClient) -> None:
    e = api.create_experiment(body())  # type: ignore[arg-type]
    assert api.experiment(e["id"])["name"] == "c" and api.unfinished("c") == api.experiment(e["id"])
    assert [x["id"] for x in api.experiments(status="running")] == [e["id"]]
    lease = api.lease(e["id"], 4, "w")
    assert lease["next"] == "work" and [s["index"] for s in lease["samples"]] == [0, 1, 2, 3]
    first, *rest = lease["samples"]
    assert api.renew_lease(first["id"], "w")["lease_expires_at"] >= first["lease_expires_at"]
    assert api.trajectory(e["id"]) is None
    trajectory = {"task": "q", "dt": 0.1, "fields": ["x"], "t": [0.0], "rows": [[1.0]], "meta": {}}
    one = api.post_result(first["id"], 1.0, agent="w", trajectory=trajectory)  # type: ignore[arg-type]
    assert one["accepted"] and not one["completed_iteration"]
    assert api.post_result(first["id"], 1.0)["accepted"]  # the same post twice counts once
    items: list[ResultItem] = [
        {"sample_id": s["id"], "return": 2.0 + k} for k, s in enumerate(rest)
    ]
    answers = api.post_results(items)
    assert [a["status"] for a in answers] == [200, 200, 200]
    assert answers[-1]["completed_iteration"]
    (row,) = api.history(e["id"])
    assert row["returns"] == [1.0, 2.0, 3.0, 4.0] and row["iteration"] == 0
    assert api.samples(e["id"], iteration=0)["samples"][0]["has_trajectory"]
    best = api.trajectory(e["id"], iteration=0)
    assert best is not None and best["trajectory"] == trajectory
    assert api.sample(first["id"])["return"] == 1.0
    assert api.pause(e["id"])["status"] == "paused"
    assert api.lease(e["id"], 1, "w", wait=0.0)["next"] == "wait"
    assert api.resume(e["id"])["status"] == "running"
    api.telemetry(e["id"], "w", {"phi": 0.1}, t=1.0)
    assert api.stop(e["id"])["status"] == "finished" and api.unfinished("c") is None
    assert api.lease(e["id"], 1, "w")["next"] == "stop"
    assert api.health()["status"] == "ok"


def test_a_refusal_says_what_the_server_answered(api: LearnerClient) -> None:
    with pytest.raises(ServerError) as missing:
        api.experiment(999)
    assert missing.value.status == 404 and missing.value.refused
    assert "999" in missing.value.detail
    with pytest.raises(ServerError) as bad:
        api.create_experiment(body(sigma0=[1.0]))  # type: ignore[arg-type]
    assert bad.value.status == 422
    assert "eta0 and sigma0 need one value per parameter" in bad.value.detail
    e = api.create_experiment(body())  # type: ignore[arg-type]
    (s, *_) = api.lease(e["id"], 1, "w")["samples"]
    api.post_result(s["id"], 1.0)
    with pytest.raises(ServerError) as conflict:
        api.post_result(s["id"], 2.0)
    assert conflict.value.status == 409 and "already" in conflict.value.detail


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0
        self.waits: list[float] = []

    def sleep(self, seconds: float) -> None:
        self.waits.append(seconds)
        self.now += seconds

    def __call__(self) -> float:
        return self.now


def test_an_absent_server_is_unreachable_within_the_budget() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, not listening: connections are refused
        clock = FakeClock()
        policy = RetryPolicy(first=1.0, cap=4.0, budget=20.0)
        with (
            LearnerClient(
                f"http://127.0.0.1:{port}", retry=policy, sleep=clock.sleep, clock=clock
            ) as c,
            pytest.raises(ServerUnreachable, match="ConnectError"),
        ):
            c.lease(1, 1, "w")  # not sent at all: safe to repeat even for a lease
    assert len(clock.waits) >= 3 and clock.now == pytest.approx(20.0)
    assert all(w <= 4.0 for w in clock.waits)


class Scripted:
    """A raw HTTP server on loopback that plays one answer per request: a (status, JSON) pair,
    or None to close the connection after reading the request (the server may have acted)."""

    def __init__(self, answers: list[tuple[int, object] | None]) -> None:
        self.answers = answers
        self.requests: list[tuple[str, dict[str, str]]] = []
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.url = f"http://127.0.0.1:{self.sock.getsockname()[1]}"
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        for answer in self.answers:
            conn, _ = self.sock.accept()
            with conn:
                head, _, rest = conn.recv(65536).partition(b"\r\n\r\n")
                lines = head.decode().split("\r\n")
                headers = {k.lower(): v for k, v in (line.split(": ", 1) for line in lines[1:])}
                length = int(headers.get("content-length", "0"))
                while len(rest) < length:
                    rest += conn.recv(65536)
                self.requests.append((lines[0], headers))
                if answer is None:
                    continue
                status, payload = answer
                data = json.dumps(payload).encode()
                conn.sendall(
                    f"HTTP/1.1 {status} X\r\ncontent-type: application/json\r\n"
                    f"content-length: {len(data)}\r\nconnection: close\r\n\r\n".encode()
                    + data
                )
        self.sock.close()


def client(url: str, **policy: object) -> LearnerClient:
    clock = FakeClock()
    return LearnerClient(
        url,
        retry=RetryPolicy(budget=10.0, **policy),
        sleep=clock.sleep,
        clock=clock,  # type: ignore[arg-type]
    )


ANSWER = {"sample_id": 1, "experiment_id": 1, "iteration": 0, "return": 1.0, "accepted": True}


def test_a_result_cut_off_after_it_was_sent_is_sent_again() -> None:
    server = Scripted([None, (200, ANSWER)])
    with client(server.url) as c:
        assert c.post_result(1, 1.0) == ANSWER
    assert len(server.requests) == 2


def test_telemetry_cut_off_after_it_was_sent_is_not_sent_again() -> None:
    server = Scripted([None, (202, {"relayed": True})])
    with client(server.url) as c, pytest.raises(ServerUnreachable):
        c.telemetry(1, "w", {"phi": 0.0}, t=0.0)
    assert len(server.requests) == 1
    assert "idempotency-key" not in server.requests[0][1]


def test_a_lease_cut_off_after_it_was_sent_is_repeated_with_its_key() -> None:
    lease = {"experiment_id": 1, "iteration": 0, "status": "running", "next": "wait"}
    answer = (200, {**lease, "retry_after": 1.0, "samples": []})
    server = Scripted([None, answer, answer])
    with client(server.url) as c:
        assert c.lease(1, 1, "w")["next"] == "wait"
        c.lease(1, 1, "w")  # a new call: a new key
    keys = [h["idempotency-key"] for _, h in server.requests]
    assert len(keys) == 3 and keys[0] == keys[1] != keys[2]


def test_a_5xx_is_retried_for_a_result_and_a_creation_and_not_for_telemetry() -> None:
    created = {"id": 1}
    server = Scripted(
        [
            (503, {"detail": "busy"}),
            (200, ANSWER),
            (500, {"detail": "boom"}),
            (201, created),
            (500, {"detail": "boom"}),
        ]
    )
    with client(server.url) as c:
        assert c.post_result(1, 1.0) == ANSWER
        assert c.create_experiment(body()) == created  # type: ignore[arg-type]
        with pytest.raises(ServerError) as e:
            c.telemetry(1, "w", {"phi": 0.0}, t=0.0)
    assert (e.value.status, e.value.detail) == (500, "boom")
    assert len(server.requests) == 5
    creations = [h["idempotency-key"] for line, h in server.requests[2:4]]
    assert creations[0] == creations[1]


def test_a_4xx_is_never_retried() -> None:
    server = Scripted([(409, {"detail": "no"}), (200, ANSWER)])
    with client(server.url) as c, pytest.raises(ServerError, match="409"):
        c.post_result(1, 1.0)
    assert len(server.requests) == 1
