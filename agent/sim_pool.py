"""Sim workers in processes on one experiment, with a progress line, until it finishes.

The first Ctrl-C (or SIGTERM) lets every worker finish and post the batch in hand; a second
one gives up at once.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import signal
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from agent.sim_worker import RETRY_BUDGET, worker_main
from ephe.cli.logs import LogSettings
from ephe.client import LearnerClient, RetryPolicy, ServerError, ServerUnreachable
from ephe.contract import Experiment, HistoryRow
from ephe.contract.exits import EXIT_FAILED, EXIT_OK, EXIT_REFUSED, EXIT_UNREACHABLE, EXIT_USAGE

log = logging.getLogger("ephe.agent")
#: a worker's outcome (sim_worker.worker_main) as the command's exit status
OUTCOME_STATUS = {
    "done": EXIT_OK,
    "mismatch": EXIT_USAGE,
    "refused": EXIT_REFUSED,
    "failed": EXIT_FAILED,
    "unreachable": EXIT_UNREACHABLE,
}


@dataclass(frozen=True)
class SimPool:
    server: str
    token: str | None = None
    workers: int = 1
    batch: int | None = None  # samples leased and simulated at once (default N)
    agent: str | None = None  # agent name prefix (default sim-<host>-<pid>)
    quiet: bool = False
    retry_budget: float = RETRY_BUDGET  # s one call keeps trying (each worker's and ours)
    log: LogSettings = field(default_factory=LogSettings)  # the workers log as the parent

    def say(self, text: str) -> None:
        if not self.quiet:
            log.info(text)

    def agent_names(self) -> list[str]:
        prefix = self.agent or f"sim-{os.uname().nodename}-{os.getpid()}"
        n = max(1, self.workers)
        return [f"{prefix}-{i}" if n > 1 else prefix for i in range(n)]


class Progress:
    """One line per finished iteration (or a live bar on a terminal) from the history."""

    def __init__(self, pool: SimPool, experiment: Experiment) -> None:
        self.pool = pool
        self.experiment = experiment
        self.seen = experiment["iteration"]
        self.bar: Any = None
        if not pool.quiet and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(
                total=experiment["max_iterations"],
                initial=self.seen,
                unit="it",
                desc=f"exp {experiment['id']} {experiment['method']}",
                file=sys.stderr,
            )

    def poll(self, client: LearnerClient) -> Experiment:
        now = client.experiment(self.experiment["id"])
        if now["iteration"] > self.seen:
            for h in client.history(self.experiment["id"], since=self.seen):
                self.report(h)
            self.seen = now["iteration"]
        return now

    def report(self, h: HistoryRow) -> None:
        text = (
            f"mean {h['mean']:.4g} ± {h['se']:.2g} (best {max(h['returns']):.4g}), "
            f"discarded {h['discarded']}"
        )
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(text)
        else:
            self.pool.say(f"experiment {self.experiment['id']} iteration {h['iteration']}: {text}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _on_signals(pool: SimPool, stop: Any, hard_stop: Any) -> Callable[[], None]:
    """Turn SIGINT/SIGTERM into ``stop`` then ``hard_stop``; returns the restorer."""
    interrupts = 0

    def on_signal(signum: int, frame: Any) -> None:
        nonlocal interrupts
        interrupts += 1
        stop.set()
        if interrupts == 1:
            pool.say("stopping: finishing and posting the current batch (Ctrl-C again to quit)")
        else:
            hard_stop.set()

    old_int = signal.signal(signal.SIGINT, on_signal)
    old_term = signal.signal(signal.SIGTERM, on_signal)

    def restore() -> None:
        signal.signal(signal.SIGINT, old_int)
        signal.signal(signal.SIGTERM, old_term)

    return restore


def supervise(pool: SimPool, experiment: Experiment) -> int:
    """Run the worker processes and report progress until the experiment finishes or Ctrl-C;
    :data:`EXIT_OK` when every worker ended well, else the status of a worker's failure
    (:data:`OUTCOME_STATUS`)."""
    ctx = mp.get_context("spawn")
    stop, hard_stop = ctx.Event(), ctx.Event()
    results: Any = ctx.Queue()
    procs = [
        ctx.Process(
            target=worker_main,
            args=(
                pool.server,
                experiment["id"],
                name,
                pool.batch,
                pool.token,
                stop,
                hard_stop,
                results,
                pool.retry_budget,
                pool.log,
            ),
            daemon=True,
        )
        for name in pool.agent_names()
    ]
    restore = _on_signals(pool, stop, hard_stop)
    for p in procs:
        p.start()
    progress = Progress(pool, experiment)
    status = EXIT_OK
    # progress is best effort: the workers keep going
    retry = RetryPolicy(budget=min(10.0, pool.retry_budget))
    try:
        with LearnerClient(
            pool.server, token=pool.token, retry=retry, should_stop=stop.is_set
        ) as client:
            while any(p.is_alive() for p in procs):
                for p in procs:
                    p.join(timeout=1.0 / len(procs))
                # the server may be restarting: the workers retry on their own
                with contextlib.suppress(ServerUnreachable, ServerError):
                    progress.poll(client)
            with contextlib.suppress(ServerUnreachable, ServerError):
                progress.poll(client)
        while not results.empty():
            agent, outcome, detail, _, _ = results.get()
            if outcome != "done":
                log.error("%s: %s", agent, detail, extra={"agent": agent, "outcome": outcome})
                status = OUTCOME_STATUS[outcome]
    finally:
        progress.close()
        for p in procs:
            if p.is_alive():
                p.terminate()
                p.join(5)
        restore()
    return status
