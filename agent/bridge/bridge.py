"""The bridge's cycle: lease θ, run it on the robot, journal the episode, post its return.

One sample at a time (a robot runs one episode at a time):

1. Post any journaled episode the server has not acknowledged (agent/bridge/replay.py).
2. Lease one sample. For each of the experiment's ``episodes_per_theta`` episodes (1 unless
   the experiment says otherwise), tell the operator where to put the robot
   (agent/bridge/robot_tasks.py) and wait (agent/bridge/operator.py).
3. Wait until every sensor is fresh, take the gyroscope's bias from the robot lying still on
   its bumper, run the episode while a thread renews the lease and another streams the pose
   to the dashboard.
4. Stop the motors, append the episode to the journal (fsync), post it (with several episodes
   per θ, their mean, and their returns as the metrics' ``episode_returns``); rest (4 s by
   default, the paper's) so the robot lies back on its bumper.

An episode the safety checks aborted for a fault of the setup (a stale sensor, a loop that
missed its deadlines) is journaled as aborted, one stopped for an impossible sensor value as
faulted (and the IMU's fusion restarted); either is run again once the sensors are fresh.
Ctrl-C (or SIGTERM) stops the motors within one tick, journals the episode as aborted and
quits. The motor board's watchdog stops the motors if the bridge itself dies.
"""

from __future__ import annotations

import logging
import math
import threading
import time
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from agent.bridge.config import BridgeConfig
from agent.bridge.episode import DT, EpisodeResult, EpisodeSettings, run_episode, sensors_fresh
from agent.bridge.journal import ABORTED, FAULTED, FINISHED, Journal
from agent.bridge.lease_keeper import LeaseKeeper
from agent.bridge.operator import Operator
from agent.bridge.replay import replay, server_store
from agent.bridge.rig import Rig
from agent.bridge.robot_tasks import (
    Placement,
    RobotTask,
    check_experiment,
    episode_meta,
    episodes_per_theta,
)
from agent.bridge.safety import FAULT_STOPS, INTERRUPTED
from agent.bridge.telemetry import TelemetrySender
from ephe.client import NO_RETRY, LearnerClient, ServerUnreachable

log = logging.getLogger("ephe.agent.bridge")

#: s, how long a gyroscope window at rest is used for the bias estimate
BIAS_WINDOW = 1.0


@dataclass(frozen=True)
class _Run:
    """What one experiment's episodes share."""

    experiment: Mapping[str, Any]
    task: RobotTask
    per_theta: int
    telemetry: TelemetrySender


class Bridge:
    def __init__(self, config: BridgeConfig, rig: Rig, client: LearnerClient) -> None:
        self.config = config
        self.rig = rig
        self.client = client
        self.journal = Journal(config.journal)
        self.agent = config.agent_name
        self.stop = threading.Event()
        self.settings = EpisodeSettings(seconds=config.episode_seconds, dt=DT)
        self.operator = Operator(config.prompt, config.place_timeout, config.place_url)
        self.finished = 0
        self.lease_interval = 40.0
        self.store_id: str | None = None
        # Clients are made once, up front: making one loads the TLS certificates, which holds
        # the interpreter for tens of milliseconds, too long to happen near an episode.
        self.keeper_client = LearnerClient(
            config.server, token=config.token, timeout=5.0, retry=NO_RETRY
        )

    def say(self, text: str) -> None:
        if not self.config.quiet:
            log.info(text)

    def wait_for_sensors(self, timeout: float | None = None) -> bool:
        start = time.monotonic()
        told = ""
        while not self.stop.is_set():
            missing = sensors_fresh(self.rig, self.settings.limits, time.monotonic())
            if missing is None:
                return True
            what = self._waiting_for(missing)
            if what != told:
                self.say(f"waiting for {what}")
                told = what
            if timeout is not None and time.monotonic() - start > timeout:
                return False
            self.stop.wait(0.05)
        return False

    def _waiting_for(self, missing: str) -> str:
        part = {"imu": self.rig.imu, "encoder": self.rig.board}.get(missing, self.rig.camera)
        describe = getattr(part, "waiting_for", None)
        return str(describe()) if describe is not None else f"the {missing} to report"

    def calibrate(self, timeout: float = 5.0) -> None:
        """Wait (up to ``timeout``) for the robot to lie still, then calibrate the IMU at rest."""
        tilt = getattr(self.rig.imu, "tilt", None)
        if tilt is None:
            return
        end = time.monotonic() + timeout
        est = tilt.calibrate_at_rest()
        while not est.still and time.monotonic() < end and not self.stop.is_set():
            self.stop.wait(0.1)
            est = tilt.calibrate_at_rest()
        if est.still:
            self.say(
                "gyroscope bias at rest: "
                + ", ".join(f"{b:+.4f}" for b in est.bias)
                + f" rad/s ({est.samples} samples)"
            )
        else:
            self.say(
                f"the robot did not lie still within {timeout:g} s; keeping the previous "
                f"gyroscope bias (rate SD up to {max(est.sd):.3f} rad/s)"
            )

    def replay(self) -> int:
        return replay(self.journal, self.client, self.agent, self.say, self.store_id)

    def run(self, experiment: Mapping[str, Any]) -> int:
        task = check_experiment(experiment)
        eid = int(experiment["id"])
        self.lease_interval = self.config.lease_interval or max(
            1.0, float(experiment.get("lease_seconds", 120.0)) / 3.0
        )
        telemetry = TelemetrySender(
            lambda: LearnerClient(
                self.config.server, token=self.config.token, timeout=1.0, retry=NO_RETRY
            ),
            eid,
            self.agent,
        ).start()
        telemetry.ready.wait(10.0)
        run = _Run(experiment, task, episodes_per_theta(experiment), telemetry)
        try:
            self.store_id = server_store(self.client)
            self._cycle(run)
        except (ServerUnreachable, KeyboardInterrupt):
            pass
        finally:
            self.rig.board.stop_motors()
            telemetry.close()
            self.keeper_client.close()
        return 0

    def _cycle(self, run: _Run) -> None:
        eid = int(run.experiment["id"])
        sample: Mapping[str, Any] | None = None
        self.replay()
        while not self.stop.is_set():
            if self.config.episodes is not None and self.finished >= self.config.episodes:
                break
            self.replay()
            if sample is None:
                try:
                    lease = self.client.lease(eid, 1, self.agent, wait=10.0)
                except ServerUnreachable as e:
                    # a lease is not repeated by the client once sent (it could take a second
                    # sample); asking again is safe here: an unanswered one expires
                    self.say(f"no answer to the lease ({e}); asking again")
                    self.stop.wait(1.0)
                    continue
                if lease["next"] == "stop":
                    self.say(f"experiment {eid} is finished")
                    break
                if not lease["samples"]:
                    self.stop.wait(min(float(lease.get("retry_after") or 1.0), 5.0))
                    continue
                sample = lease["samples"][0]
            assert sample is not None
            if not self._evaluate(run, sample):
                break
            sample = None
            self.rest()

    def _evaluate(self, run: _Run, sample: Mapping[str, Any]) -> bool:
        """Run the sample's θ on its episodes and post their mean; False if interrupted."""
        done: list[tuple[EpisodeResult, Placement]] = []
        while len(done) < run.per_theta:
            placement = run.task.placement(int(sample["index"]), len(done), run.per_theta)
            if not self.operator.place(placement, self.say, self.stop):
                return False
            if not self.wait_for_sensors():
                return False
            self.calibrate()
            result = self.episode(run, sample, placement)
            if result.counted:
                done.append((result, placement))
                if len(done) < run.per_theta:
                    self.journal.episode(self._entry(run, sample, result, "part"))
                    self.rest()
                continue
            self._failed(run, sample, result)
            if result.stop_reason == INTERRUPTED or self.stop.is_set():
                return False
            self.rest()
        self._finished(run, sample, done)
        return True

    def episode(self, run: _Run, sample: Mapping[str, Any], placement: Placement) -> EpisodeResult:
        task = run.task.controller(list(sample["theta"]))
        self.say(
            f"episode: sample {sample['id']} (iteration {sample['iteration']}, "
            f"index {sample['index']}, start {placement.name}), "
            f"θ = [{', '.join(f'{v:.4g}' for v in sample['theta'])}]"
        )
        telemetry = run.telemetry
        dropped, failed = telemetry.dropped, telemetry.failed
        with LeaseKeeper(self.keeper_client, int(sample["id"]), self.agent, self.lease_interval):
            # Starting threads and the calls before may have kept the sensor readers waiting.
            self.wait_for_sensors()
            result = run_episode(
                task,
                self.rig,
                self.settings,
                interrupted=self.stop.is_set,
                telemetry=telemetry.offer,
                meta=episode_meta(placement),
            )
        m = result.metrics
        m["telemetry_dropped"] = telemetry.dropped - dropped
        m["telemetry_failed"] = telemetry.failed - failed
        self.say(_summary(result))
        return result

    def _entry(
        self, run: _Run, sample: Mapping[str, Any], r: EpisodeResult, status: str
    ) -> dict[str, Any]:
        """The journal's record of one episode of ``sample``."""
        return {
            "key": uuid.uuid4().hex,
            "status": status,
            "experiment_id": int(sample.get("experiment_id") or run.experiment["id"]),
            "store_id": sample.get("store_id", self.store_id),
            "task": run.experiment["task"],
            "sample_id": int(sample["id"]),
            "iteration": int(sample["iteration"]),
            "index": int(sample["index"]),
            "theta": list(sample["theta"]),
            "agent": self.agent,
            "return": r.ret,
            "stop_reason": r.stop_reason,
            "metrics": r.metrics,
            "trajectory": r.trajectory.to_json(),
            "wall_time": time.time(),
        }

    def _failed(self, run: _Run, sample: Mapping[str, Any], r: EpisodeResult) -> None:
        faulted = r.stop_reason in FAULT_STOPS
        self.journal.episode(self._entry(run, sample, r, FAULTED if faulted else ABORTED))
        if faulted:
            reset = getattr(self.rig.imu, "reset", None)
            if reset is not None:
                reset()
            fault = r.metrics.get("fault", "")
            self.say(
                f"episode faulted ({r.stop_reason}: {fault}): journaled, not posted; IMU "
                "fusion restarted, sample to be run again"
            )
        else:
            self.say(f"episode aborted ({r.stop_reason}): journaled, sample to be run again")

    def _finished(
        self, run: _Run, sample: Mapping[str, Any], done: list[tuple[EpisodeResult, Placement]]
    ) -> None:
        results = [r for r, _ in done]
        entry = self._entry(run, sample, results[-1], FINISHED)
        if len(results) > 1:
            # the mean over the θ's episodes, the best episode's trajectory for the dashboard
            best = max(results, key=lambda r: r.ret)
            returns = [r.ret for r in results]
            entry["return"] = sum(returns) / len(returns)
            starts = [p.name for _, p in done]
            entry["metrics"] = {
                **best.metrics,
                "episode_returns": returns,
                "episode_starts": starts,
            }
            entry["trajectory"] = best.trajectory.to_json()
        self.journal.episode(entry)
        self.finished += 1
        self.replay()

    def rest(self) -> None:
        end = time.monotonic() + self.config.rest_seconds
        while not self.stop.is_set() and time.monotonic() < end:
            self.rig.board.stop_motors()
            self.stop.wait(min(0.05, max(0.0, end - time.monotonic())))


def _summary(result: EpisodeResult) -> str:
    m = result.metrics
    text = (
        f"return {result.ret:g} in {m['seconds']} s"
        + (f", stopped: {result.stop_reason}" if result.stop_reason else "")
        + f"; period p50 {m.get('period_p50_ms', math.nan):.3f} ms, "
        f"p99 {m.get('period_p99_ms', math.nan):.3f} ms, missed {m['missed_deadlines']}"
    )
    if "camera_frames" in m:
        text += (
            f"; camera {m['camera_frames']} frames, every "
            f"{_ms(m.get('camera_interval_p50_ms'))} ms (p50), detection "
            f"{_ms(m.get('detect_p50_ms'))} ms, target seen "
            f"{100.0 * m['visible_fraction']:.0f}% of ticks"
        )
    return text


def _ms(value: float | None) -> str:
    return "–" if value is None else f"{value:.1f}"
