"""A learner of one's own: ``ephe-server`` as a child process on loopback, for ``optimize``.

The client never imports the server (the HTTP contract is the only coupling, also here): it
starts the installed ``server`` package as a program, ``python -m server``, with a store in a
directory of its own, a fresh random token and a free port on 127.0.0.1, waits until
``/healthz`` answers, and stops it on leaving. Without the ``server`` extra installed it says
so before starting anything.
"""

from __future__ import annotations

import importlib.util
import os
import secrets
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import TracebackType
from typing import Self

import httpx

from ephe.subprocesses import end

#: what the server needs installed (``pip install 'ephe-lab[server]'``)
SERVER_MODULES = ("server", "fastapi", "uvicorn")
#: seconds to wait for a starting server's /healthz
START_TIMEOUT = 60.0


class ServerExtraMissing(RuntimeError):
    """``optimize(server=None)`` needs the learner installed in this environment."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def missing_modules() -> list[str]:
    return [m for m in SERVER_MODULES if importlib.util.find_spec(m) is None]


class LocalServer:
    """``with LocalServer() as served:`` a learner at ``served.url`` with ``served.token``.

    ``db`` keeps the store (a SQLite file) where given; by default it lives in a temporary
    directory removed on leaving.
    """

    def __init__(self, db: Path | None = None, *, start_timeout: float = START_TIMEOUT) -> None:
        missing = missing_modules()
        if missing:
            raise ServerExtraMissing(
                f"optimize(server=None) runs a learner of its own, which needs the server "
                f"extra ({', '.join(missing)} not installed): pip install 'ephe-lab[server]', "
                "or pass server='http://HOST:PORT' of a running ephe-server"
            )
        self._tmp = tempfile.TemporaryDirectory(prefix="ephe-optimize-")
        self.db = db if db is not None else Path(self._tmp.name) / "optimize.sqlite3"
        self.token = secrets.token_urlsafe(24)
        self.port = free_port()
        self.start_timeout = start_timeout
        self._log = Path(self._tmp.name) / "server.log"
        self._proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    def start(self) -> None:
        cmd = [sys.executable, "-m", "server", "--port", str(self.port), "--db", str(self.db)]
        env = {**os.environ, "EPHE_TOKEN": self.token}
        with self._log.open("ab") as log:
            self._proc = subprocess.Popen(
                [*cmd, "--log-level", "warning"], env=env, stdout=log, stderr=log
            )
        deadline = time.monotonic() + self.start_timeout
        # one client for the whole poll: each client loads the TLS trust store (tens of ms of
        # CPU), which a poll every 50 ms would take from the starting server
        with httpx.Client(timeout=1.0) as http:
            while time.monotonic() < deadline:
                if self._proc.poll() is not None:
                    raise self._failed(f"the local ephe-server exited with {self._proc.returncode}")
                try:
                    if http.get(f"{self.url}/healthz").status_code == 200:
                        return
                except httpx.TransportError:
                    pass
                time.sleep(0.05)  # polling a starting process: there is no event to wait on
        self.stop()
        raise self._failed(f"the local ephe-server did not answer in {self.start_timeout} s")

    def _failed(self, why: str) -> RuntimeError:
        tail = self._log.read_text(errors="replace")[-2000:] if self._log.exists() else ""
        return RuntimeError(f"{why}; its log ends:\n{tail}")

    def stop(self) -> None:
        proc, self._proc = self._proc, None
        if proc is not None:
            end(proc, grace=10.0)
        self._tmp.cleanup()
