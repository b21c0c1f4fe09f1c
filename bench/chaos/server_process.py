"""``python -m server`` as a child process on loopback, to kill, starve or fill a disk under."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Self

import httpx

from ephe.client.local_server import free_port
from ephe.subprocesses import end

ROOT = Path(__file__).resolve().parents[2]
#: the campaigns run the server without a token (loopback only)
NO_TOKEN = {"EPHE_TOKEN": ""}


class Served:
    """The server as a child process on 127.0.0.1, logging into a file beside its store."""

    def __init__(
        self,
        db: Path,
        port: int | None = None,
        env: dict[str, str] | None = None,
        open_files: int | None = None,
        extra: tuple[str, ...] = (),
        database: str | None = None,
    ) -> None:
        """``database``: what ``--db`` names when it is not the file ``db`` (a PostgreSQL URL;
        the log is then written beside ``db``)."""
        self.db = db
        self.database = str(db) if database is None else database
        self.port = port or free_port()
        self.env = {**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}
        self.open_files = open_files
        self.extra = extra
        self.proc: subprocess.Popen[bytes] | None = None
        self.log = db.parent / f"server-{self.port}.log"
        #: seconds the last start took until /healthz answered
        self.started_in = 0.0

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def _failed(self, why: str) -> RuntimeError:
        tail = self.log.read_text(errors="replace")[-2000:] if self.log.exists() else ""
        return RuntimeError(f"{why}; the server's log ends:\n{tail}")

    def start(self, timeout: float = 120.0) -> Self:
        """Start and wait until /healthz answers (``started_in`` says how long that took)."""
        t0 = time.monotonic()
        cmd = [sys.executable, "-m", "server", "--port", str(self.port), "--db", self.database]
        cmd += ["--log-level", "warning", *self.extra]
        if self.open_files is not None:
            # the server starts under this soft limit of open files (and raises it itself)
            cmd = ["sh", "-c", 'ulimit -Sn "$0" && exec "$@"', str(self.open_files), *cmd]
        with self.log.open("ab") as log:
            self.proc = subprocess.Popen(cmd, cwd=ROOT, env=self.env, stdout=log, stderr=log)
        # one client for the whole poll: each client loads the TLS trust store (~50 ms of CPU
        # here), which a poll every 20 ms would take from the starting server
        with httpx.Client(timeout=1) as http:
            while time.monotonic() - t0 < timeout:
                if self.proc.poll() is not None:
                    raise self._failed(f"the server exited with {self.proc.returncode}")
                try:
                    if http.get(f"{self.url}/healthz").status_code == 200:
                        if self.proc.poll() is not None:
                            raise self._failed(f"port {self.port} is answered by another process")
                        self.started_in = time.monotonic() - t0
                        return self
                except httpx.TransportError:
                    pass
                time.sleep(0.02)
        self.kill9()  # a server that never answered must not be left holding its port
        raise self._failed(f"the server did not answer /healthz in {timeout} s")

    def kill9(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(10)

    def stop(self) -> None:
        if self.proc is not None:
            end(self.proc, grace=10.0)
