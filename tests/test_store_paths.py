"""Paths that cannot name a results store (or a recording), and a store another process holds: one clear line,
exit 2, nothing written (issue 34: D2, D6, D9, D10 and its misleading messages)."""

from __future__ import annotations

import os
import sqlite3
import threading
from pathlib import Path

import pytest

from mbrl_mujoco import results
from mbrl_mujoco.cli import main as cli_main
from mbrl_mujoco.results import ResultsStore, StoreError
from test_bench import bench_args


pytestmark = pytest.mark.usefixtures("restore_threads")


def usage(argv: list[str], capsys) -> tuple[int, str]:
    try:
        code = cli_main(argv)
    except SystemExit as exit_:
        code = exit_.code
    return code, capsys.readouterr().err


COMMANDS = {
    "bench": lambda store: bench_args(Path(store), "--cell-runner", "test_bench:fake_runner")[:-2] + ["--results", store],
    "table": lambda store: ["table", "--results", store],
    "plot": lambda store: ["plot", "--results", store, "--out", "figures"],
}


def foreign(tmp_path: Path) -> Path:
    path = tmp_path / "foreign.sqlite"
    with sqlite3.connect(path) as conn:
        conn.execute("CREATE TABLE theirs (x)")
    return path


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("store, message", [
    ("file:foreign.sqlite", "results store 'file:foreign.sqlite' would be read by SQLite as a URI or an in-memory "
                            "database, not as a file; give a file path (./file:foreign.sqlite for a file of that very name)"),
    ("file:foo.db?mode=memory", "would be read by SQLite as a URI or an in-memory database"),
    (":memory:", "would be read by SQLite as a URI or an in-memory database"),
    ("", "the results store's path is empty; give a file path such as results/results.db"),
    ("x" * 300 + ".db", "its name is 303 bytes, and its file system allows"),
    ("/dev/full", "results store /dev/full is a character device, not a file; give a file path"),
    ("fifo.db", "fifo.db is a FIFO, not a file; give a file path"),
])
def test_a_path_that_cannot_name_a_store_gets_one_line_and_nothing_is_written(tmp_path, monkeypatch, capsys, command,
                                                                              store, message):
    monkeypatch.chdir(tmp_path)
    theirs = foreign(tmp_path)
    before = theirs.read_bytes()
    os.mkfifo(tmp_path / "fifo.db")
    code, err = usage(COMMANDS[command](store), capsys)
    assert code == 2
    [line] = err.strip().splitlines()
    assert line.startswith(f"mbrl-mujoco {command}: error: ") and message in line, line
    assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo.db", "foreign.sqlite"]
    assert theirs.read_bytes() == before  # the foreign database gained no tables


def test_a_store_name_that_leaves_no_room_for_the_checkpoint_folder_is_refused_by_bench(tmp_path, capsys):
    store = tmp_path / ("x" * 240 + ".db")  # fits the file system, its ".checkpoints" folder would not
    code, err = usage(COMMANDS["bench"](str(store)), capsys)
    assert code == 2 and "its name is 243 bytes, and its file system allows 235" in err
    assert not list(tmp_path.iterdir())


def test_a_one_byte_file_is_not_an_sqlite_file(tmp_path, capsys):
    path = tmp_path / "one.db"
    path.write_bytes(b"S")
    for command in ("table", "bench"):
        code, err = usage(COMMANDS[command](str(path)), capsys)
        assert code == 2 and f"{path} is not a results store (not an SQLite file); pick another path" in err, err
    assert path.read_bytes() == b"S"


def test_record_at_a_fifo_is_refused_at_once(tmp_path, capsys):
    fifo = tmp_path / "run.rrd"
    os.mkfifo(fifo)
    outcome = []
    worker = threading.Thread(target=lambda: outcome.append(usage(
        ["run", "--env", "pendulum", "--model", "det_nn", "--record", str(fifo), "--results", str(tmp_path / "r.db")],
        capsys)), daemon=True)
    worker.start()
    worker.join(timeout=30)
    if worker.is_alive():  # it hangs on the FIFO: open a writer to release it, then fail
        with open(fifo, "wb"):
            pass
        worker.join(timeout=5)
        pytest.fail("--record at a FIFO hung in argument checking")
    [(code, err)] = outcome
    assert code == 2 and "is not a regular file (a FIFO, a device or a socket)" in err
    assert not (tmp_path / "r.db").exists()


@pytest.fixture
def held(tmp_path, monkeypatch):
    """A store whose lock another connection holds (a rollback journal, as a closed store has), and a lock
    timeout of a tenth of a second."""
    path = tmp_path / "r.db"
    ResultsStore(path).close()
    monkeypatch.setattr(results, "LOCK_TIMEOUT_S", 0.1)
    other = sqlite3.connect(path, isolation_level=None)
    other.execute("BEGIN EXCLUSIVE")
    yield path
    other.execute("ROLLBACK")
    other.close()


def test_a_lock_held_too_long_says_so(held):
    for readonly in (False, True):
        with pytest.raises(StoreError) as err:
            ResultsStore(held, readonly=readonly)
        assert str(err.value).startswith(f"results store {held} is locked: another process held its lock for more "
                                         "than 0.1 s")
        assert "run the same command again once it is done" in str(err.value)
        assert "not a results store" not in str(err.value)


def test_deleting_no_runs_writes_nothing_and_reports_no_lock(tmp_path, monkeypatch):
    path = tmp_path / "r.db"
    with ResultsStore(path) as store:
        monkeypatch.setattr(results, "LOCK_TIMEOUT_S", 0.1)
        other = sqlite3.connect(path, isolation_level=None, timeout=0.1)
        other.execute("BEGIN IMMEDIATE")
        try:
            store.delete_runs([])  # before: "the deletion of runs [] was not stored" after the lock timeout
        finally:
            other.execute("ROLLBACK")
            other.close()


# -- --force keeps the finished run until its replacement has an episode ----------------------------------------


def stops_before_any_episode(config, observers) -> None:
    """A cell runner that is interrupted (Ctrl-C) before its first episode."""
    raise KeyboardInterrupt


def test_an_interrupted_force_keeps_the_finished_run_until_its_replacement_has_an_episode(tmp_path, capsys):
    from test_bench import episodes_of, runs_of

    db = tmp_path / "r.db"
    grid_args = dict(envs="pendulum", models="det_nn")
    assert cli_main(bench_args(db, "--workers", "0", "--cell-runner", "test_bench:fake_runner", **grid_args)) == 0
    before = episodes_of(db)
    assert cli_main(bench_args(db, "--workers", "0", "--force", "--cell-runner",
                               "test_store_paths:stops_before_any_episode", **grid_args)) == 130
    assert [row[3] for row in runs_of(db)] == ["done", "interrupted"]
    assert episodes_of(db) == before
    capsys.readouterr()
    assert cli_main(["table", "--results", str(db)]) == 0  # the table still has the cell
    table = capsys.readouterr().out
    assert "Pendulum" in table and "no finished runs" not in table
    assert cli_main(bench_args(db, "--workers", "0", "--force", "--cell-runner", "test_bench:fake_runner",
                               **grid_args)) == 0
    assert [row[3] for row in runs_of(db)] == ["done"]  # the old run went with the new run's first episode
    assert episodes_of(db) == before  # (the fake runner's returns are the same every time)
