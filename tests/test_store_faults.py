"""The results store under faults: a failure between any two statements of a write, a full disk, two benches on
one store, Ctrl-C, flipped bits, and a store of the previous schema version."""

from __future__ import annotations

import dataclasses
import itertools
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mbrl_mujoco import grid
from mbrl_mujoco.events import EpisodeEvent
from mbrl_mujoco.results import (SCHEMA_VERSION, ResultsStore, StoreError, StoreWriteError, StoreWriter, columns,
                                  row_checksum)
from mbrl_mujoco.statistics import summarize
from mbrl_mujoco.viz.tables import render
from test_bench import _cells, bench_args, episodes_of, fake_env, fake_runner, runs_of

CELL = {"env": "pendulum", "model": "det_nn", "backend": "mujoco", "profile": "quick"}
SEEDS = [0, 1, 2]


def _episode(e: int) -> EpisodeEvent:
    return EpisodeEvent(e, np.arange(3.0) + e, {"one_step_mse": np.full(3, 0.5 * e)}, {"planning": 0.25})


def _filled(path: Path, runs: int = 2, episodes: int = 3) -> Path:
    """A store of `runs` finished runs of seeds SEEDS, the first also with a failed attempt deleted (a gap in ids)."""
    with ResultsStore(path) as store:
        store.delete_runs([store.start_run(cell=CELL, config={"attempt": 0}, seeds=SEEDS)])
        for r in range(runs):
            run = store.start_run(cell={**CELL, "model": f"m{r}"}, config={"r": r}, seeds=SEEDS)
            for e in range(episodes):
                store.add_episode(run, SEEDS, _episode(e), wall_s=1.0)
            store.finish_run(run)
    return path


def _dump(path: Path) -> tuple:
    """Everything a store holds, read without our code."""
    with sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True) as conn:
        tables = {row[0] for row in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        return (conn.execute("PRAGMA user_version").fetchone()[0],
                *(conn.execute(f"SELECT * FROM {table} ORDER BY 1, 2").fetchall()
                  for table in ("runs", "episodes", "sqlite_sequence")),
                *([conn.execute("SELECT * FROM checkpoints ORDER BY 1").fetchall()] if "checkpoints" in tables else []))


# -- a fault between any two statements of a write ------------------------------------------------------------------


class Faulty:
    """A connection that fails at the `fail_at`-th statement inside a transaction (BEGIN and COMMIT included;
    each row of an `executemany` is a statement of its own), as a full disk or an I/O error would there."""

    def __init__(self, conn: sqlite3.Connection, fail_at: int | None):
        self._conn, self.fail_at, self.count, self._open = conn, fail_at, 0, False

    def _tick(self, sql: str) -> None:
        verb = sql.split(None, 1)[0].upper() if sql.strip() else ""
        self._open = self._open or verb == "BEGIN"
        if self._open and verb != "ROLLBACK":
            self.count += 1
            if self.count == self.fail_at:
                raise sqlite3.OperationalError("injected fault")
        self._open = self._open and verb not in ("COMMIT", "ROLLBACK")

    def execute(self, sql: str, *args):
        self._tick(sql)
        return self._conn.execute(sql, *args)

    def executemany(self, sql: str, rows):
        for row in rows:
            self.execute(sql, row)

    def __getattr__(self, name):
        return getattr(self._conn, name)


WRITES = {
    "start_run (with replacements and a claim)":
        lambda s: s.start_run(cell={**CELL, "model": "m0"}, config={"r": 0}, seeds=SEEDS, replaces=[2], claim=True),
    "add_episode": lambda s: s.add_episode(3, SEEDS, _episode(3)),
    "add_episode (with its checkpoint's record)":
        lambda s: s.add_episode(3, SEEDS, dataclasses.replace(_episode(3), checkpoint=("cell", 4, "ab" * 32))),
    "finish_run": lambda s: s.finish_run(3, error="FloatingPointError"),
    "delete_runs": lambda s: s.delete_runs([2, 3]),
}


@pytest.mark.parametrize("write", WRITES)
def test_a_fault_between_any_two_statements_leaves_the_store_as_it_was(tmp_path, write):
    original = _filled(tmp_path / "original.db")
    before = _dump(original)
    counting = Faulty(None, None)
    with ResultsStore(shutil.copy(original, tmp_path / "count.db")) as store:
        counting._conn, store._conn = store._conn, counting
        WRITES[write](store)
    assert counting.count >= 3  # BEGIN, at least one statement, COMMIT
    for k in range(1, counting.count + 1):
        path = shutil.copy(original, tmp_path / f"fault{k}.db")
        with ResultsStore(path) as store:
            store._conn = Faulty(store._conn, k)
            with pytest.raises(StoreWriteError, match=f"{path}: .* was not stored: injected fault; everything "
                                                      "stored before it is intact"):
                WRITES[write](store)
        assert _dump(path) == before, f"a fault at statement {k} of {counting.count} changed the store"


def test_a_fault_during_the_upgrade_leaves_a_version_1_store_as_it_was(tmp_path, monkeypatch):
    original = _version_1(tmp_path / "v1.db")
    before = _dump(original)
    connect = ResultsStore._connect
    faults = itertools.count(1)
    monkeypatch.setattr(ResultsStore, "_connect", lambda self, target: Faulty(connect(self, target), next(faults)))
    for k in range(1, 200):
        path = shutil.copy(original, tmp_path / "copy.db")
        try:
            ResultsStore(path).close()
        except StoreWriteError as err:
            assert f"the upgrade to schema version {SCHEMA_VERSION} was not stored: injected fault" in str(err)
            assert _dump(path) == before, f"a fault at statement {k} of the upgrade changed the store"
        else:  # more statements than the upgrade has: it went through
            assert _dump(path)[0] == SCHEMA_VERSION and k > 10
            break
    else:
        pytest.fail("the upgrade never completed")


# -- a store of schema version 1 -----------------------------------------------------------------------------------

VERSION_1 = """
CREATE TABLE runs (
    id INTEGER PRIMARY KEY AUTOINCREMENT, env TEXT NOT NULL, model TEXT NOT NULL, backend TEXT NOT NULL,
    profile TEXT NOT NULL, config_hash TEXT NOT NULL, config_json TEXT NOT NULL, seeds_json TEXT NOT NULL,
    n_seeds INTEGER NOT NULL, versions_json TEXT NOT NULL, git_rev TEXT, device TEXT, host TEXT, pid INTEGER,
    status TEXT NOT NULL CHECK (status IN ('running', 'done', 'failed')), error TEXT, started_at REAL NOT NULL,
    finished_at REAL, time_planning REAL, time_training REAL, time_simulation REAL, time_wall REAL
);
CREATE INDEX runs_cell ON runs (env, model, backend, profile, config_hash);
CREATE TABLE episodes (
    run_id INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE, seed INTEGER NOT NULL, episode INTEGER NOT NULL,
    return REAL NOT NULL, wall_s REAL, timing_json TEXT NOT NULL, diagnostics_json TEXT NOT NULL,
    PRIMARY KEY (run_id, seed, episode)
);
"""


def _version_1(path: Path) -> Path:
    """The store `_filled` writes, as version 1 wrote it (the same rows, no checksums, the old status check)."""
    rows = _dump(_filled(path.with_suffix(".v2.db")))
    with sqlite3.connect(path) as conn:
        conn.executescript(VERSION_1 + f"PRAGMA application_id = {0x4D42524C}; PRAGMA user_version = 1;")
        conn.executemany(f"INSERT INTO runs VALUES ({', '.join('?' * 22)})", [r[:22] for r in rows[1]])
        conn.executemany(f"INSERT INTO episodes VALUES ({', '.join('?' * 7)})", [r[:7] for r in rows[2]])
        conn.execute("UPDATE sqlite_sequence SET seq = 3 WHERE name = 'runs'")
    return path


def test_a_version_1_store_is_read_as_it_is_and_upgraded_when_written(tmp_path):
    path = _version_1(tmp_path / "v1.db")
    with ResultsStore(path, readonly=True) as store:
        old = store.runs()
        returns = [store.episodes(run.id).returns for run in old]
        table = render(summarize(store), "markdown")
    assert _dump(path)[0] == 1 and [run.id for run in old] == [2, 3]  # reading changes nothing
    with ResultsStore(path) as store:
        assert store.runs() == old
        np.testing.assert_array_equal([store.episodes(run.id).returns for run in old], returns)
        assert render(summarize(store), "markdown") == table
        new = store.start_run(cell=CELL, config={}, seeds=[0])
        assert new == 4  # the id sequence is kept: ids of deleted runs are never reused
        store.finish_run(new, interrupted=True)  # a status version 1 did not have
    version, runs, episodes, *_ = _dump(path)
    assert version == SCHEMA_VERSION
    assert all(row[-1] == row_checksum(row[:-1]) for row in runs + episodes)
    with sqlite3.connect(path) as conn:
        assert conn.execute("PRAGMA foreign_key_check").fetchall() == []
        assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]


def _version_2(path: Path) -> Path:
    """The store `_filled` writes, as version 2 wrote it: no platform column, checksums over the other columns."""
    _filled(path)
    with sqlite3.connect(path) as conn:
        conn.execute("DROP TABLE checkpoints")
        conn.execute("ALTER TABLE runs DROP COLUMN platform_json")
        rows = conn.execute(f"SELECT id, {', '.join(columns('runs', 2))} FROM runs").fetchall()
        conn.executemany("UPDATE runs SET checksum = ? WHERE id = ?", [(row_checksum(r[1:]), r[0]) for r in rows])
        conn.execute("PRAGMA user_version = 2")
    return path


def test_a_version_2_store_is_read_as_it_is_and_upgraded_when_written(tmp_path):
    """Its checksums are checked over its own columns; written to, it gains the platform column (empty for its
    runs) and checksums over every column, its rows otherwise as they were."""
    path = _version_2(tmp_path / "v2.db")
    with ResultsStore(path, readonly=True) as store:
        old = store.runs()
        table = render(summarize(store), "markdown")
    assert _dump(path)[0] == 2 and [run.platform for run in old] == [None, None]
    damaged = shutil.copy(path, tmp_path / "damaged.db")
    with sqlite3.connect(damaged) as conn:  # a damaged value is still found
        conn.execute("UPDATE runs SET git_rev = 'forged' WHERE id = 2")
    with pytest.raises(StoreError, match="run 2 does not match its checksum"), ResultsStore(damaged, readonly=True) as store:
        store.runs()
    with ResultsStore(path) as store:
        assert store.runs() == old and render(summarize(store), "markdown") == table
        new = store.start_run(cell=CELL, config={}, seeds=[0], platform={"cpu": "x"})
        assert store.runs()[-1].platform == {"cpu": "x"}
    version, runs, episodes, *_ = _dump(path)
    assert version == SCHEMA_VERSION == 4 and new == 4
    assert all(row[-1] == row_checksum(row[:-1]) for row in runs + episodes)


# -- a full disk ---------------------------------------------------------------------------------------------------


def _complete_episodes(path: Path) -> None:
    """Every stored episode of every run has all the run's seeds."""
    with sqlite3.connect(path) as conn:
        counts = conn.execute("SELECT r.n_seeds, COUNT(*) FROM episodes e JOIN runs r ON r.id = e.run_id"
                              " GROUP BY e.run_id, e.episode").fetchall()
    assert counts and all(n == seeds for seeds, n in counts)


def test_a_full_disk_mid_grid_stops_it_with_a_clear_error_and_whole_episodes(tmp_path):
    """SQLite's page limit stands in for the disk (the same SQLITE_FULL); the next bench, with room, finishes."""
    db = tmp_path / "r.db"
    cells = _cells(["pendulum", "reacher"], ["det_nn", "oracle"], episodes=40)
    with ResultsStore(db) as store:
        pages = store._conn.execute("PRAGMA page_count").fetchone()[0]
        store._conn.execute(f"PRAGMA max_page_count = {pages + 6}")
        with pytest.raises(StoreWriteError, match=f"results store {db}: .* was not stored: the disk is full"):
            grid.run_grid(store, cells, grid.InlineExecutor(1), runner=fake_runner)
    _complete_episodes(db)
    statuses = [row[3] for row in runs_of(db)]
    assert "done" in statuses and statuses[-1] in ("failed", "running")  # the cell that hit the limit
    with ResultsStore(db) as store:
        outcomes = grid.run_grid(store, cells, grid.InlineExecutor(1), runner=fake_runner)
        assert {o.status for o in outcomes} <= {"done", "skipped"}
    assert [row[3] for row in runs_of(db)] == ["done"] * 4
    assert len(episodes_of(db)) == 4 * 2 * 40


@pytest.fixture
def tiny_disk(tmp_path):
    """A 400 KiB file system of its own (tmpfs), where mounting one is allowed (root)."""
    mount = tmp_path / "tiny"
    mount.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=400k", "tmpfs", str(mount)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    yield mount
    subprocess.run(["umount", "-l", str(mount)], check=True)


def test_bench_on_a_filling_disk_says_so_and_keeps_whole_episodes(tiny_disk, tmp_path):
    db = tiny_disk / "r.db"
    argv = bench_args(db, "--workers", "0", "--cell-runner", "test_bench:fake_runner", envs="all", episodes=4)
    out = subprocess.run([sys.executable, "-m", "mbrl_mujoco", *argv], capture_output=True, text=True,
                         env=fake_env(), timeout=300, cwd=tmp_path)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "was not stored: the disk is full" in out.stderr and "Traceback" not in out.stderr
    _complete_episodes(db)
    with ResultsStore(db, readonly=True) as store:  # what was stored reads as before
        assert summarize(store)


# -- two benches on one store --------------------------------------------------------------------------------------


def test_two_benches_on_one_store_split_the_cells_and_run_each_once(tmp_path):
    db = tmp_path / "r.db"
    argv = [sys.executable, "-m", "mbrl_mujoco", *bench_args(db, "--workers", "1", "--threads", "1",
                                                             "--cell-runner", "test_bench:fake_runner",
                                                             models="det_nn,oracle,gp", episodes=4)]
    # The first holds its first cell until the second has claimed one, so both do some on any machine.
    go = tmp_path / "go"
    first = subprocess.Popen(argv, env=fake_env(FAKE_HOLD=str(go)), cwd=tmp_path, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
    while not db.exists() and first.poll() is None:
        time.sleep(0.05)
    second = subprocess.Popen(argv, env=fake_env(FAKE_SLEEP="0.1"), cwd=tmp_path, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 120
    while second.poll() is None and time.time() < deadline and second.pid not in {r[2] for r in _runs(db)}:
        time.sleep(0.05)
    go.touch()
    logs = [p.communicate(timeout=300)[0] for p in (first, second)]
    assert [p.returncode for p in (first, second)] == [0, 0], logs
    with sqlite3.connect(db) as conn:
        runs = conn.execute("SELECT env, model, pid, status FROM runs").fetchall()
    assert len(runs) == len({(env, model) for env, model, _, _ in runs}) == 6  # each cell run once
    assert {status for *_, status in runs} == {"done"}
    assert {pid for _, _, pid, _ in runs} == {first.pid, second.pid}  # both did some
    assert len(episodes_of(db)) == 6 * 2 * 4
    assert any("run by another bench" in log for log in logs)


# -- Ctrl-C and SIGTERM --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("sig, whole_group", [
    (signal.SIGINT, True),  # Ctrl-C in a terminal: the driver and its workers
    (signal.SIGTERM, False),  # `kill PID`
    (signal.SIGTERM, True),  # a batch scheduler's time limit, or `kill -- -PGID`
], ids=["ctrl-c", "kill", "kill-group"])
def test_a_stopped_bench_marks_its_cell_interrupted_closes_the_store_and_a_rerun_finishes_it(tmp_path, sig,
                                                                                             whole_group):
    db = tmp_path / "r.db"
    argv = [sys.executable, "-m", "mbrl_mujoco", *bench_args(db, "--workers", "1", "--threads", "1",
                                                             "--cell-runner", "test_bench:fake_runner", episodes=6)]
    # The cell holds before its second episode, so the signal finds it running however slow or fast the machine.
    # SIGINT as a terminal delivers it: a suite run in the background (a script's `&`, nohup) ignores SIGINT, and so
    # would the bench it starts, as a background job should.
    bench = subprocess.Popen(argv, env=fake_env(FAKE_HOLD=str(tmp_path / "never")), cwd=tmp_path,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    while time.time() < deadline and not (db.exists() and _stored(db) >= 2):
        assert bench.poll() is None, bench.communicate()
        time.sleep(0.05)
    if whole_group:
        os.killpg(bench.pid, sig)
    else:
        bench.send_signal(sig)
    out, err = bench.communicate(timeout=60)
    assert bench.returncode == 130, out + err
    assert "interrupted: finished episodes are stored" in err and "Traceback" not in err
    alone = shutil.copy(db, tmp_path / "alone.db")  # closed: the store file alone (a commit of it) holds every episode
    assert _stored(alone) == _stored(db) >= 2
    with sqlite3.connect(db) as conn:
        (status, error), = conn.execute("SELECT status, error FROM runs").fetchall()
    assert (status, error) == ("interrupted", "interrupted (Ctrl-C or SIGTERM)")
    rerun = subprocess.run(argv, env=fake_env(), cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    assert [row[3] for row in runs_of(db)] == ["done"] * 4
    assert len(episodes_of(db)) == 4 * 2 * 6


def _runs(db: Path) -> list[tuple]:
    """(env, model, pid, status) of every run; none while the store is being created."""
    try:
        with sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True) as conn:
            return conn.execute("SELECT env, model, pid, status FROM runs").fetchall()
    except sqlite3.OperationalError:
        return []


def _stored(db: Path) -> int:
    try:
        return len(episodes_of(db))
    except sqlite3.OperationalError:  # being created
        return 0


def test_a_run_ended_by_ctrl_c_is_interrupted(tmp_path):
    with ResultsStore(tmp_path / "r.db") as store:
        writer = StoreWriter(store, {**CELL, "model": {"name": "det_nn"}}, SEEDS)
        writer.on_run_start()
        writer.on_episode(_episode(0))
        writer.on_run_end(KeyboardInterrupt())
        (run,) = store.runs()
        assert (run.status, run.error, store.episode_count(run.id)) == (
            "interrupted", "interrupted (Ctrl-C or SIGTERM)", 3)


# -- flipped bits --------------------------------------------------------------------------------------------------


def _tiny_store(path: Path) -> Path:
    """Two finished cells in a store of 512-byte pages: small enough to flip its bits one by one."""
    _filled(path, runs=2, episodes=2)
    with sqlite3.connect(path) as conn:
        conn.execute("PRAGMA page_size = 512")
        conn.execute("VACUUM")
    return path


def _table_or_error(path: Path) -> str:
    try:
        with ResultsStore(path, readonly=True) as store:
            return render(summarize(store), "markdown")
    except StoreError as err:
        return f"error: {err}"


def _flips(tmp_path: Path, positions) -> dict[str, int]:
    original = _tiny_store(tmp_path / "original.db")
    reference = _table_or_error(original)
    assert not reference.startswith("error")
    data = original.read_bytes()
    flipped = tmp_path / "flipped.db"
    outcomes = {"same table": 0, "clear error": 0}
    for byte, bit in positions(len(data)):
        damaged = bytearray(data)
        damaged[byte] ^= 1 << bit
        flipped.write_bytes(damaged)
        try:
            table = _table_or_error(flipped)
        except Exception as err:  # noqa: BLE001  what the test is for
            pytest.fail(f"flipping bit {bit} of byte {byte}: {type(err).__name__}: {err}")
        if table.startswith("error: "):
            outcomes["clear error"] += 1
        else:
            assert table == reference, f"flipping bit {bit} of byte {byte} changed the table silently"
            outcomes["same table"] += 1
    return outcomes


def test_a_flipped_bit_gives_the_same_table_or_a_clear_error(tmp_path):
    """A sample of the bits (the slow test flips every one): the page headers and the rows most of all."""
    def positions(size):
        rng = np.random.default_rng(0)
        return [(int(byte), int(rng.integers(8))) for byte in rng.choice(size, 600, replace=False)]

    outcomes = _flips(tmp_path, positions)
    assert outcomes["clear error"] > 50 and outcomes["same table"] > 50  # both happen: the sample reaches data


@pytest.mark.slow
def test_every_flipped_bit_gives_the_same_table_or_a_clear_error(tmp_path):
    outcomes = _flips(tmp_path, lambda size: itertools.product(range(size), range(8)))
    print(outcomes)


def test_a_recording_on_a_full_disk_exits_non_zero_and_says_it_is_incomplete(tiny_disk, tmp_path, capsys):
    from mbrl_mujoco.cli import main as cli_main

    record = tiny_disk / "run.rrd"
    code = cli_main(["run", "--env", "pendulum", "--model", "det_nn", "--profile", "quick", "--episodes", "2",
                     "--n-seeds", "1", "--set", "planner.n_sequences=20", "--no-progress", "--threads", "1",
                     "--results", str(tmp_path / "r.db"), "--record", str(record), "--record-episodes", "all"])
    assert code == 1
    assert f"the recording {record} is incomplete" in capsys.readouterr().err
    with ResultsStore(tmp_path / "r.db", readonly=True) as store:  # the store, on another disk, is complete
        (run,) = store.runs()
        assert run.status == "done" and store.episode_count(run.id) == 2


class _FullAtClose:
    """A connection whose switch back to a rollback journal fails as on a full disk (the log cannot be merged)."""

    def __init__(self, conn):
        self._conn = conn

    def execute(self, sql, *args):
        if "journal_mode = DELETE" in sql or "wal_checkpoint" in sql:
            raise sqlite3.OperationalError("database or disk is full")
        return self._conn.execute(sql, *args)

    def __getattr__(self, name):
        return getattr(self._conn, name)


def test_a_store_closed_on_a_full_disk_says_its_log_must_go_with_it(tmp_path, capsys):
    """After a full-disk stop the last episodes are in the -wal file: moving only the .db loses them ("malformed"),
    so closing says so, naming the file."""
    path = _filled(tmp_path / "r.db", runs=1)
    store = ResultsStore(path)
    run = store.start_run(cell=CELL, config={"after": 1}, seeds=SEEDS)
    store.add_episode(run, SEEDS, _episode(0))
    reader = sqlite3.connect(path)  # keeps the log as a full disk would (SQLite merges it at the last close)
    reader.execute("SELECT COUNT(*) FROM runs").fetchall()
    store._conn = _FullAtClose(store._conn)
    store.close()
    err = capsys.readouterr().err
    assert f"results store {path}: its last writes are still in r.db-wal beside it" in err
    assert "keep the two files together (copy or move both)" in err
    reader.close()
    capsys.readouterr()
    ResultsStore(path).close()  # with room, the next writable opening merges them
    assert not Path(f"{path}-wal").exists() and capsys.readouterr().err == ""


def test_a_version_3_store_is_read_as_it_is_and_gains_the_records_of_checkpoints_when_written(tmp_path):
    path = _filled(tmp_path / "v3.db")
    with sqlite3.connect(path) as conn:  # as version 3 wrote it: no table of checkpoints
        conn.executescript("DROP TABLE checkpoints; PRAGMA user_version = 3;")
    before = _dump(path)
    with ResultsStore(path, readonly=True) as store:
        old = store.runs()
        assert store.checkpoint_records() == {}
    assert _dump(path) == before
    with ResultsStore(path) as store:
        assert store.runs() == old
        run = store.start_run(cell=CELL, config={"new": 1}, seeds=SEEDS)
        store.add_episode(run, SEEDS, dataclasses.replace(_episode(0), checkpoint=("cell", 1, "cd" * 32)))
        assert store.checkpoint_records() == {"cell": (1, "cd" * 32)}
    version, runs, episodes, _, checkpoints = _dump(path)
    assert version == SCHEMA_VERSION == 4 and runs[:2] == before[1]
    assert [row[-1] == row_checksum(row[:-1]) for row in checkpoints] == [True]
