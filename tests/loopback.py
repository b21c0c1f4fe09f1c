"""One-off requests to the loopback servers of the tests, through one shared client.

``httpx.get`` builds a client, and with it a TLS context that loads the CA bundle (about
50 ms of CPU on this machine), for every call: a poll at 20 ms intervals then keeps a core
busy beside the real-time processes it waits for. This client is built once per process and
keeps no connection alive, so each request opens its own, as ``httpx.get`` does (a test that
kills a server never meets a stale keep-alive connection).
"""

from __future__ import annotations

import functools
from typing import Any

import httpx


@functools.cache
def client() -> httpx.Client:
    return httpx.Client(limits=httpx.Limits(max_keepalive_connections=0))


def get(url: str, **kwargs: Any) -> httpx.Response:
    return client().get(url, **kwargs)


def post(url: str, **kwargs: Any) -> httpx.Response:
    return client().post(url, **kwargs)
