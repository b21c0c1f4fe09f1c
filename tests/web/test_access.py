"""The dashboard's door: Host and Origin on every request, the operator token, and the rule
that the page is served beyond loopback only with one (web/access.py, web/gate.py)."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator

import pytest
import viser
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect
from websockets.typing import Origin, Subprotocol

from tests import loopback
from tests.servers import ROOT
from web.access import Access, OperatorLock, startup_refusal, token_problem
from web.app import Dashboard

OPERATOR = "op-0123456789abcdef"
#: viser's page opens its websocket with this subprotocol; a foreign page can send it too.
SUBPROTOCOL = Subprotocol(f"viser-v{viser.__version__}")


@pytest.fixture(scope="module")
def dashboard() -> Iterator[Dashboard]:
    # No server behind it: the door is the dashboard's own (its feed keeps reconnecting).
    board = Dashboard("http://127.0.0.1:9", token="server-token", port=0).start()
    try:
        yield board
    finally:
        board.stop()


def test_a_foreign_origin_cannot_open_the_websocket(dashboard: Dashboard) -> None:
    url = f"ws://127.0.0.1:{dashboard.port}"
    with pytest.raises(InvalidStatus) as refused:
        connect(url, origin=Origin("http://evil.example"), subprotocols=[SUBPROTOCOL])
    assert refused.value.response.status_code == 403
    assert b"evil.example" in refused.value.response.body
    # The page's own origin opens it (and viser's version handshake proceeds).
    own = Origin(f"http://127.0.0.1:{dashboard.port}")
    with connect(url, origin=own, subprotocols=[SUBPROTOCOL]) as ws:
        assert ws.subprotocol == SUBPROTOCOL


def test_a_name_pointed_at_this_machine_gets_no_page(dashboard: Dashboard) -> None:
    # DNS rebinding: a page on evil.example re-points its name at 127.0.0.1 and reads ours.
    page = f"http://127.0.0.1:{dashboard.port}/"
    rebound = loopback.get(page, headers={"Host": f"evil.example:{dashboard.port}"})
    assert rebound.status_code == 403 and "evil.example" in rebound.text
    assert loopback.get(page).status_code == 200
    assert loopback.get(page, headers={"Host": f"localhost:{dashboard.port}"}).status_code == 200


def test_access_rules() -> None:
    loop = Access("127.0.0.1")
    assert loop.refusal({"Host": "127.0.0.1:8080"}) is None
    assert loop.refusal({"Host": "[::1]:8080", "Origin": "http://[::1]:8080"}) is None
    assert loop.refusal({"Host": "localhost:8080", "Origin": "http://localhost:8080"}) is None
    # Served on loopback, the page has no other address.
    assert loop.refusal({"Host": "10.0.0.5:8080"}) is not None
    assert loop.refusal({}) is not None
    # (The scheme may differ: behind a TLS proxy the page is https, the dashboard http.)
    for origin in ("http://localhost:8081", "http://127.0.0.1", "null", "file://"):
        assert loop.refusal({"Host": "127.0.0.1:8080", "Origin": origin}) is not None, origin
    wide = Access("0.0.0.0", allowed_hosts=("lab.example.org",))
    assert wide.refusal({"Host": "10.0.0.5:8080", "Origin": "http://10.0.0.5:8080"}) is None
    assert wide.refusal({"Host": "LAB.example.org", "Origin": "http://lab.example.org"}) is None
    assert wide.refusal({"Host": "other.example.org"}) is not None


def test_beyond_loopback_only_with_a_good_operator_token() -> None:
    assert startup_refusal("127.0.0.1", None) is None
    refusal = startup_refusal("0.0.0.0", None)
    assert refusal is not None and "--operator-token" in refusal
    assert startup_refusal("0.0.0.0", OPERATOR) is None
    with pytest.raises(ValueError, match="operator token"):
        Dashboard("http://127.0.0.1:9", host="0.0.0.0", port=0)
    for bad in ("", "short", " " * 20, "pässwörd-pässwörd-x", f" {OPERATOR}"):
        assert token_problem(bad) is not None, bad
        assert startup_refusal("127.0.0.1", bad) is not None
    assert token_problem(OPERATOR) is None


def test_the_command_refuses_to_serve_beyond_loopback_without_an_operator_token() -> None:
    command = [sys.executable, "-m", "web", "--server", "http://127.0.0.1:9"]
    done = subprocess.run(
        [*command, "--host", "0.0.0.0", "--port", "0"],
        check=False,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)},
    )
    assert done.returncode == 2
    assert "refusing to serve the page on '0.0.0.0'" in done.stderr


def test_wrong_operator_tokens_slow_every_later_attempt() -> None:
    now = [100.0]
    lock = OperatorLock(OPERATOR, lambda: now[0])
    assert lock.required
    assert lock.try_token("guess") == "wrong"
    # Even the right token waits out the delay, so guesses cannot be raced.
    assert lock.try_token(OPERATOR) == "wait"
    now[0] += 1.0
    assert lock.try_token("guess") == "wrong"
    now[0] += 1.5
    assert lock.wait_left() == pytest.approx(0.5)
    assert lock.try_token(OPERATOR) == "wait"
    now[0] += 0.5
    assert lock.try_token(OPERATOR) == "operator" and lock.failures == 0
    # No operator token configured: nobody can unlock, whatever they type.
    assert OperatorLock(None, lambda: 0.0).try_token("") == "wrong"
    assert not OperatorLock(None, lambda: 0.0, open_without_token=True).required
