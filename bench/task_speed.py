"""Environment steps per second of the lab's tasks, beside Gymnasium's CartPole.

    python -m bench.task_speed [--batches 1 20 400] [--seconds 0.5] [--tasks ...]
                               [--out bench/out/task_speed.json]

For every simulated task and batch size B it measures

* ``model.step``: the bare physics (with the task's process noise), B episodes at once;
* ``rollout``: a full step of :func:`agent.tasks.base.rollout` over whole episodes
  (observation, policy, reward, termination, and each episode's seeding and noise drawn up
  front), with a θ that keeps every episode alive to its last step (the cart-pole's LQR gain,
  the balancers' prior, the pendulum's θ = 0);

and our cart-pole as a Gymnasium vector env (``TaskVectorEnv``, random actions); and, in the
same run, Gymnasium's ``CartPole-v1`` stepped one env at a time in a Python loop
(``gymnasium.make``, with its wrappers, resetting on episode end) and its vectorized
``CartPoleVectorEnv`` (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``),
each with random actions (to compare with ``model.step``) and with our cart-pole's linear
policy computed in the loop (to compare with ``rollout``). Each figure is env-steps per second
(B × steps / time) from the best of several timed runs, each at least ``--seconds`` long, all
subjects taking turns: the minimum is the least disturbed by the other processes sharing the
machine. Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agent.tasks import TASK_IDS, get_task
from agent.tasks.base import SimTask, episode_rngs, rollout

#: θ per task that keeps every episode running to the end (no early termination)
ALIVE_THETA: dict[str, Callable[[SimTask], np.ndarray[Any, np.dtype[np.float64]]]] = {
    "pendulum": lambda task: np.zeros(len(task.param_names)),
    # the LQR gain of the cart-pole for Q = I₄, R = 1 (docs/tasks/cartpole.md)
    "cartpole": lambda task: np.array([1.0, 2.3, 32.0, 8.0]),
}

STEPS = 200  # steps per timed run of the bare model and of Gymnasium's envs
REPEATS = 5


@dataclass(frozen=True)
class Measurement:
    subject: str  # "pendulum", ..., "gymnasium CartPole-v1"
    kind: str  # "model.step", "rollout", "single env loop", "vector env"
    batch: int
    env_steps_per_second: float
    seconds_per_step: float  # of the whole batch


@dataclass(frozen=True)
class Runner:
    subject: str
    kind: str
    batch: int
    #: does some batch steps and returns how many
    run: Callable[[], int]


def timed(run: Callable[[], int], seconds: float) -> float:
    """Seconds per batch step of ``run`` repeated for at least ``seconds``."""
    steps = 0
    start = time.perf_counter()
    while True:
        steps += run()
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return elapsed / steps


def measure(runners: Sequence[Runner], seconds: float) -> list[Measurement]:
    """The fastest of REPEATS timed runs of each runner, the runners taking turns.

    Taking turns spreads the disturbance of other processes over all subjects alike, so their
    ratios (ours against Gymnasium's) are steadier than their absolute rates.
    """
    for r in runners:
        r.run()  # warm up: allocations, caches, first-call costs
    best = [np.inf] * len(runners)
    for _ in range(REPEATS):
        for k, r in enumerate(runners):
            best[k] = min(best[k], timed(r.run, seconds))
    return [
        Measurement(r.subject, r.kind, r.batch, r.batch / b, b)
        for r, b in zip(runners, best, strict=True)
    ]


def theta_for(task: SimTask) -> np.ndarray[Any, np.dtype[np.float64]]:
    make = ALIVE_THETA.get(task.id)
    return make(task) if make is not None else np.asarray(task.defaults.eta0, dtype=np.float64)


def task_runners(task: SimTask, batch: int) -> list[Runner]:
    model = task.model
    seeds = np.arange(batch, dtype=np.int64)
    state0 = model.reset(episode_rngs(seeds), np.zeros(batch, dtype=np.int64))
    noise = np.random.default_rng(0).standard_normal((STEPS, batch, model.n_noise))
    action = np.zeros((batch, model.action_low.size))

    def bare() -> int:
        state = state0
        for t in range(STEPS):
            state = model.step(state, action, noise[t])
        return STEPS

    thetas = np.tile(theta_for(task), (batch, 1))
    episode_steps = model.max_steps

    def full() -> int:
        # whole episodes, so the per-episode seeding and noise are amortized as in a real run
        result = rollout(task.id, model, task.policy, thetas, seeds)
        if int(result.steps.min()) != episode_steps:
            raise RuntimeError(f"{task.id}: an episode ended early; the rate would be wrong")
        return episode_steps

    return [Runner(task.id, "model.step", batch, bare), Runner(task.id, "rollout", batch, full)]


def gymnasium_runners(batches: Sequence[int]) -> list[Runner]:
    """Gymnasium's CartPole-v1: one env in a Python loop, and its vector env, each with random
    actions (the bare environment step) and with the linear policy the lab's cart-pole runs
    (push right when θᵀx > 0, θ the LQR gain): a whole control step, like our ``rollout``."""
    import gymnasium

    theta = np.array([1.0, 2.3, 32.0, 8.0], dtype=np.float32)
    env = gymnasium.make("CartPole-v1")
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 2, size=STEPS).tolist()

    def single() -> int:
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        return STEPS

    state = {"obs": env.reset(seed=1)[0]}

    def single_policy() -> int:
        obs = state["obs"]
        for _ in range(STEPS):
            obs, _, terminated, truncated, _ = env.step(int(float(theta @ obs) > 0.0))
            if terminated or truncated:
                obs, _ = env.reset()
        state["obs"] = obs
        return STEPS

    name = "gymnasium CartPole-v1"
    out = [
        Runner(name, "single env loop", 1, single),
        Runner(name, "single + policy", 1, single_policy),
    ]
    for batch in batches:
        if batch < 2:
            continue
        venv = gymnasium.make_vec(
            "CartPole-v1", num_envs=batch, vectorization_mode="vector_entry_point"
        )
        first_obs, _ = venv.reset(seed=0)
        vector_actions = np.random.default_rng(0).integers(0, 2, size=(STEPS, batch))
        vstate = {"obs": first_obs}

        def vector(venv: Any = venv, vector_actions: Any = vector_actions) -> int:
            for a in vector_actions:
                venv.step(a)
            return STEPS

        def vector_policy(venv: Any = venv, vstate: dict[str, Any] = vstate) -> int:
            obs = vstate["obs"]
            for _ in range(STEPS):
                obs, _, _, _, _ = venv.step((obs @ theta > 0.0).astype(np.int64))
            vstate["obs"] = obs
            return STEPS

        out.append(Runner(name, "vector env", batch, vector))
        out.append(Runner(name, "vector + policy", batch, vector_policy))
    return out


def our_vector_env_runners(batches: Sequence[int]) -> list[Runner]:
    """Our cart-pole as a Gymnasium vector env (``agent.tasks.gym_vector.TaskVectorEnv``, with
    its autoreset and normalized actions), random actions, beside Gymnasium's own."""
    from agent.tasks.gym_vector import TaskVectorEnv

    out = []
    for batch in batches:
        if batch < 2:
            continue
        venv = TaskVectorEnv("cartpole", batch)
        venv.reset(seed=0)
        actions = np.random.default_rng(0).uniform(-1.0, 1.0, size=(STEPS, batch, 1))

        def vector(venv: Any = venv, actions: Any = actions) -> int:
            for a in actions:
                venv.step(a)
            return STEPS

        out.append(Runner("cartpole", "gym vector env", batch, vector))
    return out


def simulated_tasks() -> list[SimTask]:
    tasks = []
    for task_id in TASK_IDS:
        try:
            task = get_task(task_id)
        except ImportError:  # a task whose module is not installed here
            continue
        if isinstance(task, SimTask):
            tasks.append(task)
    return tasks


def table(rows: Sequence[Measurement]) -> str:
    lines = [f"{'subject':24s} {'kind':16s} {'batch':>6s} {'env-steps/s':>14s} {'µs/step':>10s}"]
    for r in rows:
        lines.append(
            f"{r.subject:24s} {r.kind:16s} {r.batch:6d} {r.env_steps_per_second:14,.0f} "
            f"{r.seconds_per_step * 1e6:10.1f}"
        )
    return "\n".join(lines)


def cartpole_goals(rows: Sequence[Measurement], batch: int = 400) -> dict[str, Any]:
    """Our cart-pole at ``batch`` against Gymnasium's vector env and single-env loop."""

    def rate(subject: str, kind: str, b: int) -> float | None:
        for r in rows:
            if r.subject == subject and r.kind == kind and r.batch == b:
                return r.env_steps_per_second
        return None

    name = "gymnasium CartPole-v1"
    goals: dict[str, Any] = {"batch": batch}
    # like for like: the bare step against Gymnasium's step with given actions, our whole
    # rollout step against Gymnasium's step with the same linear policy computed in the loop
    pairs = {
        "model.step": ("vector env", "single env loop"),
        "rollout": ("vector + policy", "single + policy"),
        "gym vector env": ("vector env", "single env loop"),
    }
    for kind, (gym_vector_kind, gym_single_kind) in pairs.items():
        ours = rate("cartpole", kind, batch)
        gym_vec = rate(name, gym_vector_kind, batch)
        gym_single = rate(name, gym_single_kind, 1)
        if ours is None or gym_vec is None or gym_single is None:
            continue
        goals[kind] = {
            "ours": ours,
            "gymnasium": {"vector": gym_vector_kind, "single": gym_single_kind},
            "vs_gymnasium_vector": ours / gym_vec,
            "vs_gymnasium_single_loop": ours / gym_single,
            "matches_vector": ours >= gym_vec,
            "at_least_30x_single": ours >= 30 * gym_single,
        }
    return goals


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m bench.task_speed", description=(__doc__ or "").splitlines()[0]
    )
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 20, 400])
    parser.add_argument("--seconds", type=float, default=0.5, help="length of one timed run")
    parser.add_argument("--tasks", nargs="+", default=None, help="task ids (default: all)")
    parser.add_argument("--out", type=Path, default=Path("bench/out/task_speed.json"))
    args = parser.parse_args(argv)
    runners: list[Runner] = []
    for task in simulated_tasks():
        if args.tasks is not None and task.id not in args.tasks:
            continue
        for batch in args.batches:
            runners.extend(task_runners(task, batch))
    runners.extend(gymnasium_runners(args.batches))
    if args.tasks is None or "cartpole" in args.tasks:
        runners.extend(our_vector_env_runners(args.batches))
    rows = measure(runners, args.seconds)
    print(table(rows))
    goals = cartpole_goals(rows, max(args.batches))
    for kind in ("model.step", "rollout", "gym vector env"):
        if kind in goals:
            g = goals[kind]
            print(
                f"cart-pole {kind} at batch {goals['batch']}: "
                f"{g['vs_gymnasium_vector']:.2f}× Gymnasium's {g['gymnasium']['vector']}, "
                f"{g['vs_gymnasium_single_loop']:.0f}× its {g['gymnasium']['single']}"
            )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "command": "python -m bench.task_speed",
                "machine": {"platform": platform.platform(), "python": platform.python_version()},
                "steps_per_timed_run": STEPS,
                "repeats": REPEATS,
                "seconds_per_timed_run": args.seconds,
                "rows": [asdict(r) for r in rows],
                "cartpole_goals": goals,
            },
            indent=1,
        )
        + "\n"
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
