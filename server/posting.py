"""Posting results without holding up the writer: an iteration's update is computed aside.

An update can take long (CMA-ES at dimension 256: a tenth of a second and more) and it must
be committed with the result that completes its iteration. Computed on the writer thread, it
would hold up every other request, leases of other experiments included. So a result is
first tried with ``defer``: if it completes its iteration, nothing is written and the writer
hands back the update's inputs; the update is computed in a worker thread; then the result is
posted again with it and written with its update in one transaction (checked to still match
the iteration's returns; if not, computed there after all).
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing
import os
import threading
import time
from collections.abc import Sequence
from concurrent.futures import Executor, ProcessPoolExecutor

from server.errors import LearnerError
from server.iteration import PreparedUpdate, UpdateInputs, UpdateNeeded, prepare_update
from server.learner import Learner, ResultIn, ResultOutcome
from server.strategies import get_strategy
from server.writer import GroupWriter


class UpdatePool:
    """One process for updates: pycma's tell is Python code, and in a thread it would take
    the interpreter lock from the loop and the writer for as long as it runs.

    The process is forked from the server when it starts (it inherits the loaded strategies,
    so it is up in milliseconds) and ends when the server does, even on ``kill -9``: it
    watches its parent. Should it be missing or broken, updates are computed on the writer,
    as they were before (:attr:`executor` is None).
    """

    def __init__(self) -> None:
        self._pool: ProcessPoolExecutor | None = None

    def start(self) -> UpdatePool:
        try:
            pool = ProcessPoolExecutor(
                max_workers=1,
                mp_context=multiprocessing.get_context("fork"),
                initializer=_watch_parent,
                initargs=(os.getpid(),),
            )
            pool.submit(int).result(timeout=30)  # forked now, before the writer thread runs
        except Exception:  # no pool: updates stay on the writer
            return self
        self._pool = pool
        return self

    @property
    def executor(self) -> Executor | None:
        return self._pool

    def close(self) -> None:
        """Stop the pool without waiting (an update under way is dropped: its result was
        not written either, and the agent posts it again)."""
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None


#: how much lower the update process's CPU priority is than the server's (``nice``)
UPDATE_NICENESS = 10


def _watch_parent(parent: int) -> None:
    """In the pool's process: yield the CPU to the server, exit as soon as it is gone.

    An update is background work and a lease is not: on cores that are all busy (the agents
    often share the server's machine), an update computed at the server's priority takes
    the web loop's and the writer's turns, and every lease of every experiment waits."""
    with contextlib.suppress(OSError):  # not permitted: run at the server's priority
        os.nice(UPDATE_NICENESS)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(0)

    threading.Thread(target=watch, daemon=True).start()


def _prepare_job(inputs: UpdateInputs, now: float) -> PreparedUpdate:
    return prepare_update(get_strategy(inputs.method), inputs, now)


async def _prepare(learner: Learner, needed: UpdateNeeded) -> PreparedUpdate | None:
    """The update computed in ``learner.updates``; None without a ready pool or if it failed:
    the result is then written with its update computed on the writer, as before."""
    executor = None if learner.updates is None else learner.updates.executor
    if executor is None:
        return None
    loop = asyncio.get_running_loop()
    try:
        return await loop.run_in_executor(executor, _prepare_job, needed.inputs, learner.clock())
    except Exception:  # a broken pool must not lose a result: fall back to the writer
        return None


async def post_result(
    learner: Learner, writer: GroupWriter, sample_id: int, result: ResultIn
) -> ResultOutcome:
    prepared: dict[int, PreparedUpdate] = {}
    while True:
        try:
            return await writer.call(
                lambda: learner.post_result(sample_id, result, prepared=prepared, defer=True)
            )
        except UpdateNeeded as needed:
            ready = await _prepare(learner, needed)
            if ready is None:
                return await writer.call(lambda: learner.post_result(sample_id, result))
            prepared[needed.sample_id] = ready


async def post_results(
    learner: Learner, writer: GroupWriter, items: Sequence[tuple[int, ResultIn]]
) -> list[ResultOutcome | LearnerError]:
    prepared: dict[int, PreparedUpdate] = {}
    while True:
        try:
            return await writer.call(
                lambda: learner.post_results(items, prepared=prepared, defer=True)
            )
        except UpdateNeeded as needed:
            # each round adds one sample's update, so this ends within len(items) rounds
            ready = await _prepare(learner, needed)
            if ready is None:
                return await writer.call(lambda: learner.post_results(items))
            prepared[needed.sample_id] = ready
