"""The learner's HTTP API as every Python client calls it: one method per route, typed answers.

The sim worker, the robot bridge, the dashboard and the benchmarks use this class. Answers are
the wire types of :mod:`ephe.contract` (plain dicts at run time). A failed call is repeated
only when that is safe (:mod:`ephe.client.retry`); what finally fails raises
:class:`~ephe.client.errors.ServerError` (the server answered no) or
:class:`~ephe.client.errors.ServerUnreachable`. httpx's client is thread-safe, so threads may
share one instance.
"""

from __future__ import annotations

import logging
import random
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from email.utils import parsedate_to_datetime
from typing import Any, Literal, cast

import httpx

from ephe.client.errors import ServerError, ServerUnreachable, server_error, unreachable
from ephe.client.lifecycle import LifecycleCalls
from ephe.client.retry import RetryPolicy, Safety
from ephe.contract import (
    BatchAnswer,
    BatchItemAnswer,
    Experiment,
    ExperimentBody,
    ExperimentStatus,
    Health,
    HistoryRow,
    Info,
    LeaseAnswer,
    MethodInfo,
    Rejected,
    RenewAnswer,
    ResultAnswer,
    ResultBody,
    ResultItem,
    SampleDetail,
    SampleList,
    StatusAction,
    TrajectoryJSON,
)

REPEATABLE, KEYED, ONCE = Safety.REPEATABLE, Safety.KEYED, Safety.ONCE
log = logging.getLogger("ephe.client")


def auth_headers(token: str | None) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"} if token else {}


class LearnerClient(LifecycleCalls):
    """Calls of the learner's ``/api``; ``should_stop`` ends a retry loop early. The calls of
    an experiment's labels, list pages, archive, delete and export are in
    :class:`~ephe.client.lifecycle.LifecycleCalls`."""

    def __init__(
        self,
        base_url: str,
        *,
        token: str | None = None,
        timeout: float = 30.0,
        retry: RetryPolicy | None = None,
        should_stop: Callable[[], bool] = lambda: False,
        transport: httpx.BaseTransport | None = None,
        sleep: Callable[[float], None] = time.sleep,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self.token = token
        self.timeout = timeout
        self.retry = retry or RetryPolicy()
        self.should_stop = should_stop
        self._sleep = sleep
        self._clock = clock
        self._http = httpx.Client(
            base_url=self.base_url,
            headers=auth_headers(token),
            timeout=timeout,
            transport=transport,
        )
        self._rng = random.Random()
        #: calls repeated after a failure, over this client's life
        self.retries = 0
        #: the server's clock minus ours, from the ``Date`` header; 0 within its 1 s grain
        self.clock_offset = 0.0

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> LearnerClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the one request loop ---------------------------------------------------------------

    def request(
        self,
        method: str,
        path: str,
        *,
        safety: Safety,
        json: Any = None,
        params: Mapping[str, Any] | None = None,
        timeout: float | None = None,
        read: Callable[[httpx.Response], Any] | None = None,
    ) -> Any:
        """One call, repeated as :class:`RetryPolicy` allows; its JSON answer, or ``read``'s."""
        what = f"{method} {path}"
        # one key per logical call, the same on each of its retries
        headers = {"Idempotency-Key": uuid.uuid4().hex} if safety is KEYED else {}
        query = {k: v for k, v in (params or {}).items() if v is not None}
        start = self._clock()
        delays = self.retry.delays(self._rng)
        while True:
            try:
                response = self._http.request(
                    method,
                    path,
                    json=json,
                    params=query,
                    headers=headers,
                    timeout=self.timeout if timeout is None else timeout,
                )
            except httpx.TransportError as e:
                error: ServerError | ServerUnreachable = unreachable(what, self.base_url, e)
                repeat = self.retry.may_repeat(safety, e)
                cause: Exception = e
            else:
                self._observe_clock(response)
                if response.status_code < 400:
                    return response.json() if read is None else read(response)
                error = server_error(response, what)
                repeat = response.status_code >= 500 and self.retry.may_repeat(safety, None)
                cause = error
            waited = self._clock() - start
            if not repeat or waited >= self.retry.budget or self.should_stop():
                if isinstance(error, ServerUnreachable) and waited > 0:
                    raise ServerUnreachable(f"{error} (for {waited:.1f} s)") from cause
                raise error from (None if cause is error else cause)
            self.retries += 1
            delay = min(next(delays), max(0.0, self.retry.budget - waited))
            reason = str(error) if cause is error else f"{type(cause).__name__}: {cause}"
            log.warning(
                "%s at %s failed (%s); retrying in %.2f s (%.1f s of %g s spent)",
                what,
                self.base_url,
                reason,
                delay,
                waited,
                self.retry.budget,
                extra={"url": self.base_url, "request": what, "reason": reason},
            )
            self._sleep(delay)

    def _observe_clock(self, response: httpx.Response) -> None:
        date = response.headers.get("date")
        if not date:
            return
        try:
            offset = parsedate_to_datetime(date).timestamp() - time.time()
        except (TypeError, ValueError):
            return
        # The header has a 1 s grain: only a clearly different clock is corrected for.
        self.clock_offset = offset if abs(offset) > 2.0 else 0.0

    def _get(self, path: str, **params: Any) -> Any:
        return self.request("GET", path, safety=REPEATABLE, params=params)

    # -- the service --------------------------------------------------------------------------

    def health(self) -> Health:
        return cast(Health, self._get("/healthz"))

    def info(self) -> Info:
        return cast(Info, self._get("/api/info"))

    def methods(self) -> list[MethodInfo]:
        return cast(list[MethodInfo], self._get("/api/methods"))

    # -- experiments --------------------------------------------------------------------------

    def create_experiment(self, body: ExperimentBody) -> Experiment:
        answer = self.request("POST", "/api/experiments", safety=KEYED, json=body)
        return cast(Experiment, answer)

    def experiments(self, status: ExperimentStatus | None = None) -> list[Experiment]:
        return cast(list[Experiment], self._get("/api/experiments", status=status))

    def experiment(self, experiment_id: int) -> Experiment:
        return cast(Experiment, self._get(f"/api/experiments/{experiment_id}"))

    def unfinished(self, name: str) -> Experiment | None:
        """The unfinished experiment named ``name``, if there is one."""
        for e in self.experiments():
            if e["name"] == name and e["status"] != "finished":
                return e
        return None

    def set_status(self, experiment_id: int, action: StatusAction) -> Experiment:
        path = f"/api/experiments/{experiment_id}/{action}"
        return cast(Experiment, self.request("POST", path, safety=REPEATABLE))

    def pause(self, experiment_id: int) -> Experiment:
        return self.set_status(experiment_id, "pause")

    def resume(self, experiment_id: int) -> Experiment:
        return self.set_status(experiment_id, "resume")

    def stop(self, experiment_id: int) -> Experiment:
        return self.set_status(experiment_id, "stop")

    def history(self, experiment_id: int, since: int = 0) -> list[HistoryRow]:
        path = f"/api/experiments/{experiment_id}/history"
        return cast(list[HistoryRow], self._get(path, since=since))

    def samples(self, experiment_id: int, iteration: int | None = None) -> SampleList:
        path = f"/api/experiments/{experiment_id}/samples"
        return cast(SampleList, self._get(path, iteration=iteration))

    def sample(self, sample_id: int) -> SampleDetail:
        return cast(SampleDetail, self._get(f"/api/samples/{sample_id}"))

    def trajectory(
        self,
        experiment_id: int,
        iteration: int | None = None,
        which: Literal["best", "latest"] = "best",
    ) -> SampleDetail | None:
        """The best (or latest) sample with a trajectory of an iteration; None if none has."""
        path = f"/api/experiments/{experiment_id}/trajectory"
        try:
            return cast(SampleDetail, self._get(path, iteration=iteration, which=which))
        except ServerError as e:
            if e.status == 404:
                return None
            raise

    def rejected(self, experiment_id: int, limit: int = 100) -> list[Rejected]:
        path = f"/api/experiments/{experiment_id}/rejected"
        return cast(list[Rejected], self._get(path, limit=limit))

    # -- an agent's work ----------------------------------------------------------------------

    def lease(self, experiment_id: int, count: int, agent: str, wait: float = 0.0) -> LeaseAnswer:
        """Up to ``count`` samples of the current iteration; with ``wait`` > 0 the server holds
        the request up to that many seconds for one to become free (long poll)."""
        answer = self.request(
            "POST",
            f"/api/experiments/{experiment_id}/samples",
            safety=KEYED,
            json={"count": count, "agent": agent, "wait": wait},
            timeout=self.timeout + wait,
        )
        return cast(LeaseAnswer, answer)

    def post_result(
        self,
        sample_id: int,
        ret: float,
        *,
        agent: str | None = None,
        trajectory: TrajectoryJSON | None = None,
        metrics: Mapping[str, Any] | None = None,
        store_id: str | None = None,
        experiment_id: int | None = None,
    ) -> ResultAnswer:
        body = result_body(
            ret,
            agent=agent,
            trajectory=trajectory,
            metrics=metrics,
            store_id=store_id,
            experiment_id=experiment_id,
        )
        path = f"/api/samples/{sample_id}/result"
        return cast(ResultAnswer, self.request("POST", path, safety=REPEATABLE, json=body))

    def post_results(self, results: Sequence[ResultItem]) -> list[BatchItemAnswer]:
        """Many results in one request, each judged as if posted alone; one answer each (its
        ``status`` is what the single-result route would have answered)."""
        answer = self.request(
            "POST", "/api/results", safety=REPEATABLE, json={"results": list(results)}
        )
        return cast(BatchAnswer, answer)["results"]

    def renew_lease(self, sample_id: int, agent: str) -> RenewAnswer:
        path = f"/api/samples/{sample_id}/lease"
        answer = self.request("POST", path, safety=REPEATABLE, json={"agent": agent})
        return cast(RenewAnswer, answer)

    def telemetry(
        self, experiment_id: int, agent: str, pose: Mapping[str, Any], t: float | None
    ) -> None:
        self.request(
            "POST",
            f"/api/experiments/{experiment_id}/telemetry",
            safety=ONCE,
            json={"agent": agent, "pose": dict(pose), "t": t},
        )


def result_body(
    ret: float,
    *,
    agent: str | None = None,
    trajectory: TrajectoryJSON | None = None,
    metrics: Mapping[str, Any] | None = None,
    store_id: str | None = None,
    experiment_id: int | None = None,
) -> ResultBody:
    """A result's JSON; optional fields left out when None."""
    body: ResultBody = {"return": float(ret), "metrics": dict(metrics or {})}
    if agent is not None:
        body["agent"] = agent
    if trajectory is not None:
        body["trajectory"] = trajectory
    if store_id is not None:
        body["store_id"] = store_id
    if experiment_id is not None:
        body["experiment_id"] = experiment_id
    return body
