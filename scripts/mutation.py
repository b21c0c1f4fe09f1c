"""Mutation testing of the modules whose promises matter most, each against its own tests.

Run through ``scripts/mutation`` (see ``docs/testing.md``). For every module it makes a scratch
copy of this working tree (so nothing is written here and a run on another branch's tree is
independent), adds a ``[tool.mutmut]`` section to the copy's ``pyproject.toml`` naming that one
module and its tests, and runs mutmut 3 there: every mutant is one small change to one function
(an operator, a constant, an argument dropped), and mutmut runs only the tests that call that
function. A mutant that no test notices is a promise nobody checks; ``docs/testing.md`` lists the
ones left and why each is harmless.

Not run in CI: a module takes minutes, and the score is a review aid, not a gate.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Tests that need a browser, a real-time loop or many server processes are left out: their
#: modules' behaviour is checked by the fast tests of the same package, and a mutant run of
#: them would take the budget of the whole run.
FAST = "not slow and not browser and not realtime"


@dataclass(frozen=True)
class Target:
    """One module (or package) to mutate and the tests that speak for its behaviour."""

    name: str
    mutate: tuple[str, ...]  # glob patterns, relative to the tree's root
    tests: tuple[str, ...]
    pytest_args: tuple[str, ...] = ()
    #: mutmut's mutation types not made in this module (each with its reason where used)
    disabled: tuple[str, ...] = ()
    #: files the ``mutate`` patterns match that another target mutates
    exclude: tuple[str, ...] = ()


#: The strategies' tests that go through HTTP: each would start a server per mutant, and the
#: same updates are checked on the pure strategies by the other files.
STRATEGY_TESTS = ("tests/strategies",)
STRATEGY_ARGS = (
    "--ignore=tests/strategies/test_overflow_http.py",
    "--ignore=tests/strategies/test_methods_route.py",
)


def _strategy(stem: str) -> Target:
    return Target(stem, (f"server/strategies/{stem}.py",), STRATEGY_TESTS, STRATEGY_ARGS)


def _server(*names: str) -> tuple[str, ...]:
    return tuple(f"tests/server/{n}.py" for n in names)


#: The learner's, the writer's and the store's focused tests: they call them directly (on an
#: injected clock, with a recording connection) or through one in-thread server, so a mutant
#: runs in seconds. The rest of tests/server (deadlines, doors, fuzzing, kill -9) checks the
#: HTTP layer and would make every mutant pay for it.
WRITER_TESTS = _server(
    "test_writer", "test_writer_batches", "test_writer_hooks_thread", "test_commit_order",
    # a request that met another replica's locks, run again alone (PostgreSQL's lock order)
    "test_lock_order", "test_writer_retries",
)  # fmt: skip
LEARNER_TESTS = _server(
    "test_learner", "test_lease_answers", "test_spec_and_status_words", "test_leases",
    "test_update_aside", "test_commit_order", "test_full_disk",
)  # fmt: skip
STORE_TESTS = _server(
    "test_store", "test_store_reads", "test_store_faults", "test_integrity", "test_identity",
    "test_leases", "test_writer", "test_commit_order", "test_full_disk", "test_fault_kinds",
    "test_store_lists", "test_store_reports",
    # and PostgreSQL's: its dialect, the event link between replicas and their lock order
    "test_postgres_store", "test_store_postgres", "test_schema_lock", "test_lock_order",
    "test_event_link",
)  # fmt: skip
#: The PostgreSQL dialect's code (it runs only on a real PostgreSQL server: tests/conftest.py,
#: and one server per run, :func:`_shared_postgres`) is a target of its own, so that a budget
#: can be split between the two and each reports its own score.
PG_FILES = ("server/store/postgres.py", "server/store/notify.py")

SQL_CASE = ("string.lower", "string.upper")

#: In the order a run takes them: the modules whose promises matter most and score lowest first.
TARGETS: tuple[Target, ...] = (
    # Case changes of the store's strings are left out: they are SQL, whose keywords and names
    # SQLite reads case-insensitively (equivalent mutants by the hundred), or messages. A
    # quoted value inside its SQL is still checked by the "XX" wrap of the whole statement.
    Target("store", ("server/store/*.py",), STORE_TESTS, disabled=SQL_CASE, exclude=PG_FILES),
    Target("store/postgres", PG_FILES, STORE_TESTS, disabled=SQL_CASE),
    # A mutant that hangs the writer's thread (its loop's exit test inverted, a wait never
    # woken) would cost mutmut's whole timeout: a short per-test limit fails it in seconds, and
    # the thread method ends the test process even when the hung thread ignores signals.
    Target(
        "writer",
        ("server/writer.py",),
        WRITER_TESTS,
        pytest_args=("--timeout=10", "--timeout-method=thread"),
    ),
    # The learner and the pieces it was split into (an iteration's update, refusals, records,
    # its queries).
    Target(
        "learner",
        (
            "server/learner.py",
            "server/iteration.py",
            "server/refusal.py",
            "server/records.py",
            "server/reading.py",
        ),
        LEARNER_TESTS,
    ),
    Target(
        "bridge/episode",
        ("agent/bridge/episode.py",),
        (
            "tests/bridge/test_episode.py",
            "tests/bridge/test_episode_stops.py",
            "tests/bridge/test_episode_metrics.py",
            "tests/bridge/test_episode_records.py",
            "tests/bridge/test_episode_end.py",
            "tests/bridge/test_plausibility.py",
            "tests/bridge/test_approach_episode.py",
        ),
    ),
    Target(
        "bridge/safety",
        ("agent/bridge/safety.py", "agent/bridge/plausibility.py"),
        (
            "tests/bridge/test_safety.py",
            "tests/bridge/test_safety_limits.py",
            "tests/bridge/test_plausibility.py",
            "tests/bridge/test_plausibility_edges.py",
        ),
    ),
    Target(
        "web/curves",
        ("web/curves.py",),
        ("tests/web/test_curves.py", "tests/web/test_curve_layout.py"),
    ),
    Target(
        "web/plots",
        ("web/plots.py",),
        (
            "tests/web/test_plots.py",
            "tests/web/test_plot_objects.py",
            "tests/web/test_curve_layout.py",
        ),
    ),
    *(
        _strategy(stem)
        for stem in (
            "ephe",
            "fem",
            "pgpe",
            "nes",
            "cma_es",
            "reps",
            "reuse",
            "pooled",
            "trust",
            "baselines",
            "ranking",
            "cma_weights",
            "scaling",
            "mirrored_cw",
        )
    ),
)


@dataclass(frozen=True)
class Score:
    target: Target
    counts: Counter[str]
    seconds: float
    finished: bool
    workdir: Path

    @property
    def tested(self) -> int:
        """Mutants that ran against at least one test."""
        return self.counts["killed"] + self.counts["timeout"] + self.counts["survived"]

    @property
    def score(self) -> float | None:
        """Killed (a timeout is a kill: the mutant hung a test) over tested."""
        if self.tested == 0:
            return None
        return 100.0 * (self.counts["killed"] + self.counts["timeout"]) / self.tested


def _select(names: list[str]) -> list[Target]:
    if not names:
        return list(TARGETS)
    chosen = []
    for name in names:
        hits = [t for t in TARGETS if t.name == name or name in t.mutate]
        if not hits:
            known = ", ".join(t.name for t in TARGETS)
            raise SystemExit(f"unknown module {name!r}; known: {known}")
        chosen.extend(hits)
    return chosen


def _tree_files() -> list[str]:
    """The working tree as it is (tracked and new files, not ignored ones)."""
    out = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        check=True,
        capture_output=True,
    ).stdout
    return [p for p in out.decode().split("\0") if p and (ROOT / p).is_file()]


def _toml_list(items: tuple[str, ...] | list[str]) -> str:
    return "[" + ", ".join(f'"{i}"' for i in items) + "]"


def _refresh(work: Path) -> bool:
    """Bring an earlier run's scratch copy up to this tree (False: there is none). mutmut
    keeps its results and re-tests only what changed: the mutants of every edited function,
    and of every function an edited test covers."""
    if not (work / "mutants").is_dir():
        return False
    for rel in _tree_files():
        dest = work / rel
        if (
            rel != "pyproject.toml"
            and dest.is_file()
            and dest.read_bytes() == (ROOT / rel).read_bytes()
        ):
            continue
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, dest)
    return True


def _prepare(target: Target, base: Path, again: bool = False) -> Path:
    work = base / target.name.replace("/", "-")
    if not (again and _refresh(work)):
        if work.exists():
            shutil.rmtree(work)
        work.mkdir(parents=True)
        for rel in _tree_files():
            dest = work / rel
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, dest)
    packages = sorted(
        p.name for p in work.iterdir() if p.is_dir() and (p / "__init__.py").is_file()
    )
    packages = [p for p in packages if p != "tests"]
    tests = [t for t in target.tests if (work / t).exists()]
    for gone in sorted(set(target.tests) - set(tests)):
        print(f"  {gone} is not in this tree: left out", file=sys.stderr)
    section = f"""

[tool.mutmut]
source_paths = {_toml_list(packages)}
only_mutate = {_toml_list(target.mutate)}
do_not_mutate = {_toml_list(target.exclude)}
pytest_add_cli_args_test_selection = {_toml_list(tests)}
pytest_add_cli_args = {_toml_list(["-m", FAST, "-p", "no:cacheprovider", *target.pytest_args])}
use_git_change_detection = false
disable_mutation_types = {_toml_list(target.disabled)}
"""
    (work / "pyproject.toml").write_text((ROOT / "pyproject.toml").read_text() + section)
    return work


@contextmanager
def _shared_postgres() -> Iterator[dict[str, str]]:
    """One PostgreSQL server for a whole run, named to every mutant's test session: started
    per session (tests/conftest.py), it cost each mutant that reaches PostgreSQL 1.5 s or
    more. Nothing when PostgreSQL is not installed (those tests skip, as they do anywhere)."""
    sys.path.insert(0, str(ROOT))
    from bench.postgres_cluster import SHARED_ENV, PostgresCluster, find_bindir

    bindir = find_bindir()
    if bindir is None:
        yield {}
        return
    cluster = PostgresCluster(bindir).start()
    try:
        yield {SHARED_ENV: cluster.url()}
    finally:
        cluster.stop()


def _mutmut(
    work: Path, *args: str, timeout: float | None = None, env_extra: dict[str, str] | None = None
) -> tuple[str, bool]:
    """Run mutmut in ``work``; returns its output and whether it finished within ``timeout``."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(OPENBLAS_NUM_THREADS="1", PYTHONHASHSEED="0", **(env_extra or {}))
    log = work / f"mutmut-{args[0]}.log"
    with log.open("w") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "mutmut", *args],
            cwd=work,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        try:
            proc.wait(timeout=timeout)
            finished = True
        except subprocess.TimeoutExpired:
            # Out of budget: stop this run (its own process group only) and keep what it found.
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            finished = False
    return log.read_text(errors="replace"), finished


RESULT = re.compile(r"^\s+(\S+__mutmut_\d+): (.+)$", re.MULTILINE)


def _statuses(work: Path) -> dict[str, str]:
    text, _ = _mutmut(work, "results", "--all", "true", timeout=300)
    return dict(RESULT.findall(text))


def run_target(
    target: Target, base: Path, budget_s: float, jobs: int, again: bool = False
) -> Score:
    work = _prepare(target, base, again)
    start = time.monotonic()
    with _shared_postgres() as env:
        args = ("run", "--max-children", str(jobs))
        _, finished = _mutmut(work, *args, timeout=budget_s, env_extra=env)
    seconds = time.monotonic() - start
    statuses = _statuses(work)
    counts = Counter(statuses.values())
    if not statuses and finished:
        print(f"  mutmut made no mutants; see {work / 'mutmut-run.log'}", file=sys.stderr)
    return Score(target, counts, seconds, finished, work)


#: Prints every named mutant's diff in one process (``mutmut show`` takes one per mutant).
_SHOW = """
import sys
from mutmut.mutation.diff_apply import get_diff_for_mutant
for name in sys.argv[1:]:
    print("@@@ " + name)
    print(get_diff_for_mutant(name))
"""


def _survivors(score: Score) -> str:
    names = [n for n, s in _statuses(score.workdir).items() if s == "survived"]
    if not names:
        return ""
    out = subprocess.run(
        [sys.executable, "-c", _SHOW, *names],
        cwd=score.workdir,
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )
    if out.returncode != 0:  # another mutmut version: one `mutmut show` per mutant
        text = "".join("@@@ " + n + "\n" + _mutmut(score.workdir, "show", n)[0] for n in names)
    else:
        text = out.stdout
    chunks = []
    for block in text.split("@@@ ")[1:]:
        name, _, diff = block.partition("\n")
        lines = [ln for ln in diff.splitlines() if ln[:1] in "+-" and ln[:3] not in ("+++", "---")]
        chunks.append(f"{name}\n" + "\n".join(f"    {ln}" for ln in lines))
    return "\n".join(chunks)


def _table(scores: list[Score]) -> str:
    head = f"{'module':<18} {'mutants':>7} {'killed':>6} {'timeout':>7} {'survived':>8} "
    head += f"{'no tests':>8} {'unrun':>5} {'score':>6} {'minutes':>7}"
    rows = [head, "-" * len(head)]
    for s in scores:
        c = s.counts
        pct = "-" if s.score is None else f"{s.score:.1f}%"
        ran = ("killed", "timeout", "survived", "no tests")
        unrun = sum(v for k, v in c.items() if k not in ran)
        rows.append(
            f"{s.target.name:<18} {sum(c.values()):>7} {c['killed']:>6} {c['timeout']:>7} "
            f"{c['survived']:>8} {c['no tests']:>8} {unrun:>5} {pct:>6} {s.seconds / 60:>7.1f}"
            + ("" if s.finished else "  (budget ran out)")
        )
    return "\n".join(rows)


EXAMPLES = """\
examples (scripts/mutation runs this at nice 15; one module at a time on shared cores):
  scripts/mutation --list                             the modules and their tests
  scripts/mutation --module store --survivors         one module, each survivor's diff
  scripts/mutation --module writer --module learner --budget-minutes 40
  scripts/mutation --budget-minutes 240               every module, lowest scores first

Each module runs mutmut 3 in a scratch copy of this tree (--workdir), against its focused
tests (fast ones only); the budget is shared, and time a module leaves goes to the next.
The score is killed (a timeout counts) over killed + survived. docs/testing.md records the
scores per module and why each survivor is harmless.
"""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--module",
        action="append",
        default=[],
        help="a module to mutate (repeatable), by name or path; default: all, in order: "
        + ", ".join(t.name for t in TARGETS),
    )
    p.add_argument(
        "--budget-minutes",
        type=float,
        default=60.0,
        help="wall-clock budget of the whole run, shared among the modules (default 60)",
    )
    p.add_argument(
        "--jobs", type=int, default=1, help="mutants tested at once (default 1: cores are shared)"
    )
    p.add_argument(
        "--workdir",
        type=Path,
        default=Path(tempfile.gettempdir()) / "ephe-mutation",
        help="where the scratch copies go; `mutmut show NAME` works in each afterwards",
    )
    p.add_argument("--survivors", action="store_true", help="print each surviving mutant's diff")
    p.add_argument(
        "--again",
        action="store_true",
        help="continue an earlier run's scratch copy: bring in the tree's changes and re-test "
        "only the mutants they may decide (those of edited functions, and of the functions "
        "edited tests cover)",
    )
    p.add_argument("--list", action="store_true", help="list the modules and their tests; stop")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    targets = _select(args.module)
    if args.list:
        for t in targets:
            print(f"{t.name:<18} {' '.join(t.mutate):<45} {' '.join(t.tests)}")
        return 0
    deadline = time.monotonic() + args.budget_minutes * 60
    scores = []
    for i, target in enumerate(targets):
        left = deadline - time.monotonic()
        if left <= 0:
            print(f"== {target.name}: not run, the budget is spent")
            continue
        # Time a module leaves unused goes to the ones after it.
        share = left / (len(targets) - i)
        print(f"== {target.name}: up to {share / 60:.1f} min", flush=True)
        score = run_target(target, args.workdir, share, args.jobs, args.again)
        scores.append(score)
        print(_table([score]).splitlines()[-1], flush=True)
        if args.survivors and score.counts["survived"]:
            print(_survivors(score), flush=True)
    print()
    print(_table(scores))
    below = [s.target.name for s in scores if s.score is not None and s.score < 90.0]
    if below:
        print(f"below 90%: {', '.join(below)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
