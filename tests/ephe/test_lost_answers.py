"""Answers lost after the server acted: the client's retry gets the first answer, and the
server made exactly one experiment and one lease (a TCP proxy on loopback cuts the answer)."""

from __future__ import annotations

import json
import socket
import threading
from collections.abc import Iterator

import pytest

from ephe.client import LearnerClient, RetryPolicy
from tests.servers import ThreadServer, experiment_body


def _read_message(sock: socket.socket, buffer: bytearray) -> bytes | None:
    """One HTTP message (head and Content-Length body) from ``sock``; None once it closed."""
    while b"\r\n\r\n" not in buffer:
        chunk = sock.recv(65536)
        if not chunk:
            return None
        buffer += chunk
    head_end = buffer.index(b"\r\n\r\n") + 4
    length = 0
    for line in bytes(buffer[:head_end]).split(b"\r\n"):
        name, _, value = line.partition(b":")
        if name.strip().lower() == b"content-length":
            length = int(value)
    while len(buffer) < head_end + length:
        chunk = sock.recv(65536)
        if not chunk:
            return None
        buffer += chunk
    message = bytes(buffer[: head_end + length])
    del buffer[: head_end + length]
    return message


class CuttingProxy:
    """Forwards each request to the server and reads the server's whole answer; for the
    first request whose request line starts with one of ``cut``, it then closes the client's
    connection instead of passing the answer on: the server acted, the client never heard."""

    def __init__(self, upstream: int, cut: list[bytes]) -> None:
        self.upstream = upstream
        self.cut = list(cut)
        self.cut_answers: list[bytes] = []
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.url = f"http://127.0.0.1:{self.sock.getsockname()[1]}"
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        with conn, socket.create_connection(("127.0.0.1", self.upstream)) as up:
            inbox, upbox = bytearray(), bytearray()
            while (request := _read_message(conn, inbox)) is not None:
                up.sendall(request)
                answer = _read_message(up, upbox)
                assert answer is not None
                hit = next((c for c in self.cut if request.startswith(c)), None)
                if hit is not None:
                    self.cut.remove(hit)
                    self.cut_answers.append(answer)
                    return  # the connection closes with the answer unsent
                conn.sendall(answer)

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def direct(live: ThreadServer) -> Iterator[LearnerClient]:
    with LearnerClient(live.url, retry=RetryPolicy(budget=0.0)) as c:
        yield c


def _body(message: bytes) -> object:
    return json.loads(message.partition(b"\r\n\r\n")[2])


def _through(proxy: CuttingProxy) -> LearnerClient:
    return LearnerClient(proxy.url, retry=RetryPolicy(budget=10.0), sleep=lambda s: None)


def test_a_creation_whose_answer_was_lost_is_answered_the_first_answer(
    live: ThreadServer, direct: LearnerClient
) -> None:
    proxy = CuttingProxy(live.port, [b"POST /api/experiments "])
    with _through(proxy) as c:
        made = c.create_experiment(experiment_body(name="once"))  # type: ignore[arg-type]
    proxy.close()
    (lost,) = proxy.cut_answers
    assert lost.startswith(b"HTTP/1.1 201 ") and _body(lost) == made  # the first answer
    assert [e["id"] for e in direct.experiments()] == [made["id"]]  # exactly one


def test_a_lease_whose_answer_was_lost_is_answered_the_same_samples(
    live: ThreadServer, direct: LearnerClient
) -> None:
    exp = direct.create_experiment(experiment_body())  # type: ignore[arg-type]
    proxy = CuttingProxy(live.port, [f"POST /api/experiments/{exp['id']}/samples".encode()])
    with _through(proxy) as c:
        lease = c.lease(exp["id"], 2, "w")
        assert c.retries == 1
    proxy.close()
    (lost,) = proxy.cut_answers
    assert _body(lost) == lease and [s["index"] for s in lease["samples"]] == [0, 1]
    progress = direct.experiment(exp["id"])["progress"]
    assert (progress["leased"], progress["free"]) == (2, 2)  # one lease of two, not two
