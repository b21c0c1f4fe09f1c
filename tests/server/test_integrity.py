"""A damaged store is refused at start and on demand; an online backup is whole and sound."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import pytest

from ephe.contract.exits import EXIT_FAILED
from server.cli import main
from server.learner import ExperimentSpec, Learner, ResultIn
from server.store import Store, StoreDamaged
from tests.servers import ROOT


def fill(store: Store, experiments: int = 3, iterations: int = 3) -> Learner:
    learner = Learner(store)
    for _ in range(experiments):
        view = learner.create_experiment(
            ExperimentSpec(
                name="e",
                task="t",
                method="ephe-ab-mean",
                param_names=[f"p{j}" for j in range(50)],
                eta0=[0.0] * 50,
                sigma0=[1.0] * 50,
                n_per_iteration=20,
            )
        )
        run(learner, view.row.id, iterations)
    return learner


def run(learner: Learner, experiment_id: int, iterations: int) -> None:
    for _ in range(iterations):
        for s in learner.lease(experiment_id, 20, "a").samples:
            learner.post_result(s.id, ResultIn(ret=1.0 + s.idx))


@pytest.fixture(scope="module")
def sound(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    db = tmp_path_factory.mktemp("sound") / "lab.sqlite3"
    store = Store.open(db)
    fill(store)
    store.close()
    assert not Path(f"{db}-wal").exists()  # closed cleanly: everything is in the file
    return db.read_bytes()


DAMAGE: dict[str, Callable[[bytes], bytes]] = {
    "truncated": lambda b: b[: len(b) // 2],
    "overwritten in the middle": lambda b: b[:8192] + bytes(range(256)) * 32 + b[16384:],
    "overwritten header": lambda b: b"not a database at all" + b[21:],
    "emptied (0 bytes)": lambda b: b"",
}


@pytest.mark.parametrize("kind", DAMAGE)
def test_a_damaged_store_is_refused_with_what_to_do(
    kind: str, sound: bytes, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    db = tmp_path / "lab.sqlite3"
    db.write_bytes(DAMAGE[kind](sound))
    with pytest.raises(StoreDamaged) as refused:
        Store.open(db)
    message = str(refused.value)
    assert str(db) in message and "backup" in message and "-wal" in message
    assert main(["check", "--db", str(db)]) == 1
    assert "restore the latest backup" in capsys.readouterr().err
    assert db.read_bytes() == DAMAGE[kind](sound)  # refused without touching it


def test_the_server_refuses_to_start_on_a_damaged_store(sound: bytes, tmp_path: Path) -> None:
    db = tmp_path / "lab.sqlite3"
    db.write_bytes(DAMAGE["truncated"](sound))
    done = subprocess.run(
        [sys.executable, "-m", "server", "--port", "1", "--db", str(db)],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == EXIT_FAILED
    assert "malformed" in done.stderr and "ephe-server backup" in done.stderr
    assert "Traceback" not in done.stderr


def test_a_sound_store_passes_the_check(
    sound: bytes, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    db = tmp_path / "lab.sqlite3"
    db.write_bytes(sound)
    assert main(["check", "--db", str(db)]) == 0
    assert capsys.readouterr().out.strip().endswith(": ok")
    assert main(["check", "--db", str(tmp_path / "none.sqlite3")]) == 2
    Store.open(db).close()


def test_an_online_backup_is_a_consistent_snapshot_while_results_commit(
    sound: bytes, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    db = tmp_path / "lab.sqlite3"
    db.write_bytes(sound)
    store = Store.open(db)
    learner = Learner(store)
    stop = threading.Event()
    errors: list[BaseException] = []

    def keep_posting() -> None:
        try:
            while not stop.is_set():
                run(learner, 1, 1)
        except BaseException as e:  # reported below
            errors.append(e)

    writer = threading.Thread(target=keep_posting)
    writer.start()
    try:
        out = tmp_path / "backups" / "lab.bak"
        for _ in range(3):
            assert main(["backup", "--db", str(db), "--out", str(out)]) == 0
    finally:
        stop.set()
        writer.join(30)
    assert errors == []
    assert "checked" in capsys.readouterr().out
    assert not out.with_name("lab.bak.partial").exists()
    copy = Store.open(out)
    with copy.read() as r:
        rows = r.experiments()
        assert [e.id for e in rows] == [1, 2, 3]
        # an update and the iteration it ends are one transaction: a torn copy breaks this
        for e in rows:
            assert len(r.updates(e.id)) == e.iteration
    assert rows[0].iteration >= 3
    copy.close()
    store.close()
    assert main(["backup", "--db", str(db), "--out", str(db)]) == 1


def test_check_and_backup_find_the_store_in_ephe_db_as_the_server_does(
    sound: bytes,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    db = tmp_path / "lab.sqlite3"
    db.write_bytes(sound)
    monkeypatch.setenv("EPHE_DB", str(db))
    assert main(["check"]) == 0
    assert capsys.readouterr().out.strip() == f"{db}: ok"
    out = tmp_path / "lab.bak"
    assert main(["backup", "--out", str(out)]) == 0
    assert out.exists() and capsys.readouterr().out.startswith(f"{out}:")
    # the command line wins over the environment
    assert main(["check", "--db", str(tmp_path / "none.sqlite3")]) == 2
    monkeypatch.setenv("EPHE_DB", "postgresql://lab@db/ephe")
    capsys.readouterr()
    assert main(["backup", "--out", str(out)]) == EXIT_FAILED
    assert "pg_dump" in capsys.readouterr().err
    assert main(["check", "--db", str(db)]) == 0
