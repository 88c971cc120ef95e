"""The benchmark grid: resume after a hard kill, failures recorded, bad input refused before any work, Ray = local."""

from __future__ import annotations

import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
import zlib
from dataclasses import replace
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from mbrl_mujoco import grid
from mbrl_mujoco.cli import main as cli_main
from mbrl_mujoco.commands.bench import parse_names
from mbrl_mujoco.events import EpisodeEvent
from mbrl_mujoco.models import MODEL_NAMES
from mbrl_mujoco.results import CellTaken, ResultsStore, StoreError
from mbrl_mujoco.tasks import TASK_NAMES

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent


# -- a stand-in for the loop's run_cell: deterministic returns, optional failure ------------------------------------


def fake_return(env: str, model: str, seed: int, episode: int) -> float:
    return -float(zlib.crc32(f"{env}/{model}/{seed}/{episode}".encode()) % 10_000) / 10.0


def fake_runner(config, observers) -> None:
    """Reports `config.episodes` episodes of made-up returns; FAKE_FAIL='env/model' fails; each episode takes
    FAKE_SLEEP seconds (default 0). With FAKE_HOLD=PATH, before episode 1 it waits until PATH exists (at most two
    minutes): a bench that cannot finish before a test has signalled it."""
    from mbrl_mujoco.config import config_to_dict

    seeds = list(config.seeds)
    for observer in observers:
        observer.on_run_start(config_to_dict(config), seeds)
    for episode in range(config.episodes):
        if os.environ.get("FAKE_FAIL") == f"{config.env}/{config.model.name}" and episode == 1:
            raise FloatingPointError("model diverged: NaN in the training loss")
        deadline = time.time() + 120
        while episode == 1 and "FAKE_HOLD" in os.environ and not Path(os.environ["FAKE_HOLD"]).exists() \
                and time.time() < deadline:
            time.sleep(0.05)
        time.sleep(float(os.environ.get("FAKE_SLEEP", "0")))
        returns = np.array([fake_return(config.env, config.model.name, s, episode) for s in seeds])
        event = EpisodeEvent(
            episode=episode, returns=returns,
            diagnostics={"one_step_mse": np.full(len(seeds), 0.1 * episode)},
            timing={"planning": 0.01, "training": 0.02, "simulation": 0.003},
        )
        for observer in observers:
            observer.on_episode(event)
    for observer in observers:
        observer.on_run_end(None)


def bench_args(results: Path, *extra: str, envs="pendulum,reacher", models="det_nn,oracle", episodes=3) -> list[str]:
    return ["bench", "--envs", envs, "--models", models, "--n-seeds", "2", "--profile", "quick", "--device", "cpu",
            "--set", f"episodes={episodes}", "--results", str(results), *extra]


def fake_env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), env.get("PYTHONPATH", "")])
    env.update(extra)
    return env


def episodes_of(path: Path) -> list[tuple]:
    with sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True) as conn:
        return conn.execute(
            "SELECT r.env, r.model, e.seed, e.episode, e.return FROM episodes e JOIN runs r ON r.id = e.run_id"
            " ORDER BY r.env, r.model, e.seed, e.episode"
        ).fetchall()


def runs_of(path: Path) -> list[tuple]:
    with sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True) as conn:
        return conn.execute("SELECT id, env, model, status, started_at FROM runs ORDER BY id").fetchall()


# -- the grid API with the fake runner --------------------------------------------------------------------------


def test_grid_runs_every_cell_and_records_a_failure(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("FAKE_FAIL", "reacher/det_nn")
    monkeypatch.setenv("PYTHONPATH", str(TESTS))
    db = tmp_path / "r.db"
    code = cli_main(bench_args(db, "--workers", "2", "--cell-runner", "test_bench:fake_runner"))
    assert code == 1  # one cell failed
    out = capsys.readouterr()
    assert "1 failed" in out.out and "model diverged" in out.out
    with ResultsStore(db, readonly=True) as store:
        status = {(r.env, r.model): r.status for r in store.runs()}
        assert status == {("pendulum", "det_nn"): "done", ("pendulum", "oracle"): "done",
                          ("reacher", "det_nn"): "failed", ("reacher", "oracle"): "done"}
        failed = store.runs(status="failed")[0]
        assert "FloatingPointError: model diverged" in failed.error
        assert store.episode_count(failed.id) == 2  # episode 0 of both seeds, committed before the failure
        done = store.runs(env="pendulum", model="det_nn")[0]
        eps = store.episodes(done.id)
        expected = [[fake_return("pendulum", "det_nn", s, e) for e in range(3)] for s in (0, 1)]
        np.testing.assert_array_equal(eps.returns, expected)
        assert done.time_planning == pytest.approx(0.03) and done.time_wall > 0

    # Re-running retries the failed cell only; the finished ones keep their rows.
    before = {r[0]: r for r in runs_of(db) if r[3] == "done"}
    monkeypatch.delenv("FAKE_FAIL")
    assert cli_main(bench_args(db, "--workers", "0", "--cell-runner", "test_bench:fake_runner")) == 0
    after = runs_of(db)
    assert all(before[i] in after for i in before)
    assert [r[3] for r in after] == ["done"] * 4
    rows = episodes_of(db)
    assert len(rows) == len(set(r[:4] for r in rows)) == 4 * 2 * 3


def test_a_run_records_the_platform_of_the_worker_that_ran_it(tmp_path, monkeypatch):
    """The worker's threads (as `--threads` set them, not the driver's) and the kernel variables it ran under."""
    monkeypatch.setenv("PYTHONPATH", str(TESTS))
    monkeypatch.setenv("MKL_CBWR", "COMPATIBLE")
    db = tmp_path / "r.db"
    assert cli_main(bench_args(db, "--workers", "1", "--threads", "1", "--cell-runner", "test_bench:fake_runner",
                               envs="pendulum", models="det_nn")) == 0
    with ResultsStore(db, readonly=True) as store:
        [run] = store.runs()
    assert run.platform["torch"]["threads"] == 1 and run.platform["environment"]["MKL_CBWR"] == "COMPATIBLE"


def test_force_redoes_everything(tmp_path, monkeypatch):
    db = tmp_path / "r.db"
    args = bench_args(db, "--workers", "0", "--cell-runner", "test_bench:fake_runner", envs="pendulum", models="det_nn")
    assert cli_main(args) == 0
    first = runs_of(db)
    assert cli_main(args) == 0
    assert runs_of(db) == first  # finished: skipped
    assert cli_main(args + ["--force"]) == 0
    second = runs_of(db)
    assert len(second) == 1 and second[0][0] != first[0][0]
    assert len(episodes_of(db)) == 2 * 3


def test_changed_configuration_is_a_new_run(tmp_path, monkeypatch):
    db = tmp_path / "r.db"
    base = bench_args(db, "--workers", "0", "--cell-runner", "test_bench:fake_runner", envs="pendulum", models="det_nn")
    assert cli_main(base) == 0
    assert cli_main(base + ["--set", "planner.n_sequences=50"]) == 0
    assert [r[3] for r in runs_of(db)] == ["done", "done"]  # both configurations kept


def test_two_variants_are_two_rows_a_rerun_skips_both_and_force_redoes_one(tmp_path, capsys):
    import json

    from mbrl_mujoco.statistics import summarize
    from mbrl_mujoco.viz import plots

    db = tmp_path / "r.db"
    faithful = bench_args(db, "--workers", "0", "--cell-runner", "test_bench:fake_runner", envs="pendulum",
                          models="gp")
    ours = faithful + ["--variant", "ours"]
    assert cli_main(faithful) == 0 and cli_main(ours) == 0
    first = runs_of(db)
    assert [r[3] for r in first] == ["done", "done"]
    assert cli_main(faithful) == 0 and cli_main(ours) == 0
    assert runs_of(db) == first  # both finished: both skipped
    assert cli_main(ours + ["--force"]) == 0
    after = runs_of(db)
    assert first[0] in after and first[1] not in after and len(after) == 2  # --force on one leaves the other
    capsys.readouterr()

    markdown = _table_text(db)  # bench_args sets episodes=3, itself a difference from the profile
    assert "| Gaussian Process · episodes=3 |" in markdown and "| Gaussian Process · ours · episodes=3 |" in markdown
    assert "Gaussian Process · ours · episodes=3" in _table_text(db, "latex")
    assert [r["variant"] for r in json.loads(_table_text(db, "json"))["cells"]] == ["episodes=3", "ours · episodes=3"]
    assert _table_text(db, "csv").count("\nquick,mujoco,mujoco,pendulum,gp,") == 2
    with ResultsStore(db, readonly=True) as store:
        cells = summarize(store)
    ax = plots.figure_curves(cells, "pendulum", [c.row for c in cells]).axes[0]
    assert [line.get_label() for line in ax.get_lines()] == ["Gaussian Process · episodes=3",
                                                             "Gaussian Process · ours · episodes=3"]
    assert ax.get_lines()[0].get_linestyle() != ax.get_lines()[1].get_linestyle()  # same colour, two line styles
    assert ax.get_lines()[0].get_color() == ax.get_lines()[1].get_color()


def test_seeds_run_separately_pool_into_the_lockstep_table(tmp_path):
    """`--seeds` runs a few seeds of a cell at a time; the summary pools them into what one lockstep run gives."""
    from mbrl_mujoco.statistics import summarize

    def bench(db, *seeds):
        argv = bench_args(db, "--workers", "0", "--cell-runner", "test_bench:fake_runner", envs="pendulum",
                          models="det_nn")
        if seeds:
            at = argv.index("--n-seeds")
            argv[at:at + 2] = ["--seeds", ",".join(map(str, seeds))]
        assert cli_main(argv) == 0

    lockstep, split = tmp_path / "lockstep.db", tmp_path / "split.db"
    bench(lockstep)
    bench(split, 1)
    bench(split, 0)
    runs = runs_of(split)
    bench(split, 1)
    assert runs_of(split) == runs  # seed 1 is finished: skipped
    with ResultsStore(lockstep, readonly=True) as a, ResultsStore(split, readonly=True) as b:
        (one,), (pooled,) = summarize(a), summarize(b)
    assert len(pooled.run_ids) == 2 and len(one.run_ids) == 1
    np.testing.assert_array_equal(pooled.returns, one.returns)
    assert (pooled.mean, pooled.se, pooled.count) == (one.mean, one.se, one.count)
    assert pooled.diagnostics == one.diagnostics
    assert pooled.timing["planning"] == pytest.approx(one.timing["planning"] * 2)  # each run reports its own time


def test_bad_seed_list_fails_before_any_work(tmp_path, capsys):
    db = tmp_path / "r.db"
    argv = bench_args(db, "--cell-runner", "test_bench:fake_runner")
    at = argv.index("--n-seeds")
    for bad, message in [("1,x", "expected comma-separated non-negative integers"), ("2,2", "seeds must be distinct")]:
        argv[at:at + 2] = ["--seeds", bad]
        with pytest.raises(SystemExit):
            cli_main(argv)
        assert message in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli_main(bench_args(db, "--seeds", "1"))  # bench_args gives --n-seeds too
    assert "argument --seeds: not allowed with argument --n-seeds" in capsys.readouterr().err
    assert not db.exists()


def test_worker_that_dies_is_recorded_and_the_grid_goes_on(tmp_path):
    db = tmp_path / "r.db"
    cells = _cells(["pendulum", "reacher"], ["det_nn"])
    with ResultsStore(db) as store:
        outcomes = grid.run_grid(store, cells, grid.LocalExecutor(2, 1), runner=_dying_runner)
        by_env = {o.cell.env: o for o in outcomes}
        assert by_env["pendulum"].status == "failed" and "exit code 9" in by_env["pendulum"].error
        assert by_env["reacher"].status == "done"
        assert {r.env: r.status for r in store.runs()} == {"pendulum": "failed", "reacher": "done"}


def _dying_runner(config, observers) -> None:
    if config.env == "pendulum":
        os._exit(9)  # as if killed by the OOM killer
    fake_runner(config, observers)


def _cells(envs, models, episodes=3):
    from mbrl_mujoco.commands.bench import config_resolver
    from argparse import Namespace

    args = Namespace(n_seeds=2, seeds=None, profile="quick", episodes=None, device="cpu", backend="mujoco", variant=None)
    return grid.make_cells(envs, models, config_resolver(args, {"episodes": str(episodes)}))


# -- resume under a hard kill -------------------------------------------------------------------------------------


def _pause(config):
    """An observer that pauses for a minute after each episode of the cell named by PAUSE_CELL ('env/model'): a
    wide, deterministic window in which to kill the process mid-cell."""
    from mbrl_mujoco.events import BaseObserver

    class Pause(BaseObserver):
        def on_episode(self, event):
            if os.environ.get("PAUSE_CELL") == f"{config.env}/{config.model.name}":
                time.sleep(60)

    return Pause()


def paused_real_runner(config, observers) -> None:
    """The real loop without checkpoints, pausing (`_pause`)."""
    from mbrl_mujoco.loop import run_cell

    run_cell(config, [*observers, _pause(config)])


def paused_checkpointed_runner(config, observers) -> None:
    """bench's own runner, with its checkpoints in CHECKPOINTS, pausing (`_pause`)."""
    from mbrl_mujoco.grid import CheckpointedRunner

    CheckpointedRunner(Path(os.environ["CHECKPOINTS"]))(config, [*observers, _pause(config)])


def test_a_killed_cell_resumes_after_its_last_episode(tmp_path, capsys):
    """SIGKILL a bench in the pause after a cell's first episode; the rerun (bench's default runner, its checkpoints
    beside the store) reports the saved episode again without running it, runs the rest, and stores what an
    uninterrupted bench stores. Before it, a dry run estimates only the episodes left."""
    killed, clean = tmp_path / "killed.db", tmp_path / "clean.db"
    checkpoints = tmp_path / "killed.db.checkpoints"
    grid_args = dict(envs="pendulum", models="det_nn", episodes=4)
    command = lambda db, *extra: [sys.executable, "-m", "mbrl_mujoco",  # noqa: E731
                                  *bench_args(db, "--workers", "1", "--threads", "1", *extra, **grid_args)]
    proc = subprocess.Popen(command(killed, "--cell-runner", "test_bench:paused_checkpointed_runner"), cwd=tmp_path,
                            env=fake_env(PAUSE_CELL="pendulum/det_nn", CHECKPOINTS=str(checkpoints)),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    _kill_when(proc, lambda: killed.exists() and list(checkpoints.glob("*.pt")) and len(_wall_of_episodes(killed)) == 2,
               "the cell never finished its first episode")
    first_episode = _wall_of_episodes(killed)

    # Its estimate is of the episodes its checkpoint does not hold.
    from mbrl_mujoco.profiles import cost_estimate
    from mbrl_mujoco.results import git_revision

    git_revision.cache_clear()  # (this process's, as a fresh bench reads it: the checkout's HEAD may have moved)
    assert cli_main(bench_args(killed, "--dry-run", **grid_args)) == 0
    [line, _] = capsys.readouterr().out.splitlines()
    [cell] = _cells(["pendulum"], ["det_nn"], 4)
    assert "4 episodes (1 in its checkpoint)" in line
    assert line.split()[-2] == f"{cost_estimate(cell.config, start=1) / 3600:.2f}"

    out = subprocess.run(command(killed), cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert [r[3] for r in runs_of(killed)] == ["done"]
    assert _wall_of_episodes(killed)[:2] == first_episode  # episode 0 as stored before, not run again
    assert not list(checkpoints.iterdir())  # removed once the run finished
    assert cli_main(bench_args(clean, "--workers", "0", "--threads", "1", **grid_args)) == 0
    assert episodes_of(killed) == episodes_of(clean)


def _kill_when(proc: subprocess.Popen, ready: Callable[[], bool], failure: str) -> None:
    """SIGKILL `proc` as soon as `ready()` (polled for up to 5 minutes); fail the test with `failure` and its output
    if it never is."""
    try:
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None:
            if ready():
                break
            time.sleep(0.05)
        else:
            pytest.fail(f"{failure}: " + proc.communicate(timeout=5)[0].decode())
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()


def _wall_of_episodes(db: Path) -> list[tuple]:
    with sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True) as conn:
        return conn.execute("SELECT seed, episode, return, wall_s FROM episodes ORDER BY episode, seed").fetchall()


def test_resume_after_sigkill_stores_every_episode_once(tmp_path):
    """The real loop (quick profile, 2 seeds, 4 episodes, 2 cells): SIGKILL the driver while its second cell pauses
    after its first episode; the rerun keeps the finished cell, restarts the interrupted one, and the table equals
    that of an uninterrupted run."""
    killed, clean = tmp_path / "killed.db", tmp_path / "clean.db"
    grid_args = dict(envs="inverted_pendulum,pendulum", models="det_nn", episodes=4)
    # one torch thread: results must not depend on the thread count, and on a shared machine more threads crawl
    command = lambda db, *extra: [sys.executable, "-m", "mbrl_mujoco",  # noqa: E731
                                  *bench_args(db, "--workers", "1", "--threads", "1", *extra, **grid_args)]
    proc = subprocess.Popen(command(killed, "--cell-runner", "test_bench:paused_real_runner"), cwd=tmp_path,
                            env=fake_env(PAUSE_CELL="pendulum/det_nn"), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    _kill_when(proc, lambda: _finished_one_and_midway_through_another(killed),
               "the grid never got midway through its second cell")
    before = runs_of(killed)
    assert sorted(r[3] for r in before) == ["done", "running"]
    assert len(episodes_of(killed)) == 2 * 4 + 2  # one cell complete, the other's first episode of two seeds

    out = subprocess.run(command(killed), cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "1 cells run, 1 finished earlier" in out.stdout
    after = runs_of(killed)
    assert [r for r in before if r[3] == "done"][0] in after  # the finished cell was not re-run
    assert [r[3] for r in after] == ["done", "done"]
    rows = episodes_of(killed)
    assert len(rows) == len({r[:4] for r in rows}) == 2 * 2 * 4  # every (cell, seed, episode) exactly once

    # the uninterrupted run, in this process (--workers 0): the same numbers whatever process ran the cells
    assert cli_main(bench_args(clean, "--workers", "0", "--threads", "1", **grid_args)) == 0
    assert rows == episodes_of(clean)
    tables = [_table_text(db) for db in (killed, clean)]
    returns = [t.split("### Compute time")[0] for t in tables]  # wall-clock times differ, of course
    assert "### Returns" in returns[0] and returns[0] == returns[1]


def _table_text(db: Path, fmt: str = "markdown") -> str:
    from mbrl_mujoco.statistics import summarize
    from mbrl_mujoco.viz.tables import render

    with ResultsStore(db, readonly=True) as store:
        return render(summarize(store), fmt)


def _finished_one_and_midway_through_another(db: Path) -> bool:
    if not db.exists():
        return False
    try:
        runs, rows = runs_of(db), episodes_of(db)
    except sqlite3.OperationalError:  # the store is being created
        return False
    running = [(env, model) for _, env, model, status, _ in runs if status == "running"]
    return any(r[3] == "done" for r in runs) and bool(running) and any(row[:2] == running[0] for row in rows)


# -- bad input: refused before any work, and never damaging a store ------------------------------------------------


@pytest.mark.parametrize(
    "option, value, message",
    [
        ("--envs", "pendulum,walker", "unknown task 'walker'; valid tasks: " + ", ".join(TASK_NAMES)),
        ("--models", "det_nn,bnn", "unknown model 'bnn'; valid models: " + ", ".join(MODEL_NAMES)),
        ("--envs", " , ", "the list of tasks is empty"),
        ("--models", "", "the list of models is empty"),
        ("--n-seeds", "0", "--n-seeds: expected a positive integer, got 0"),
        ("--workers", "-1", "--workers must be 0 (run in this process) or more, got -1"),
        ("--threads", "0", "--threads: expected a positive integer, got 0"),
        ("--episodes", "x", "--episodes: expected a positive integer, got 'x'"),
        ("--profile", "fast", "--profile: invalid choice: 'fast' (choose from 'paper', 'quick')"),
        ("--backend", "bullet", "--backend: invalid choice: 'bullet' (choose from 'mujoco', 'pybullet')"),
        ("--device", "tpu", "--device: invalid choice: 'tpu' (choose from 'auto', 'cpu', 'cuda')"),
        ("--cell-runner", "test_bench:no_such_runner", "--cell-runner 'test_bench:no_such_runner' cannot be loaded"),
        ("--cell-runner", "no_such_module:run", "--cell-runner 'no_such_module:run' cannot be loaded"),
        ("--variant", "theirs", "--variant: invalid choice: 'theirs' (choose from 'ours')"),
        ("--set", "model.gp_kernel=shared", "no model of the grid (det_nn, oracle) uses the setting model.gp_kernel"),
    ],
)
def test_bad_options_fail_before_any_work(tmp_path, capsys, option, value, message):
    db = tmp_path / "r.db"
    argv = bench_args(db, "--cell-runner", "test_bench:fake_runner")
    if option in argv:
        argv[argv.index(option) + 1] = value
    else:
        argv += [option, value]
    try:
        code = cli_main(argv)
    except SystemExit as exit_:  # argparse's own checks
        code = exit_.code
    assert code == 2
    assert message in capsys.readouterr().err
    assert not db.exists()


def test_progress_counts_cells_and_estimates_from_the_episodes_left(monkeypatch):
    """Plain lines (no terminal): the ETA is elapsed time per finished episode times the episodes left, and a failed
    cell's unrun episodes leave the estimate."""
    import io
    from types import SimpleNamespace

    from mbrl_mujoco.commands import bench

    now = [0.0]
    monkeypatch.setattr(bench.time, "perf_counter", lambda: now[0])
    a, b = (SimpleNamespace(label=label, episodes=10) for label in ("pendulum/gp", "reacher/gp"))
    stream = io.StringIO()
    progress = bench.GridProgress(SimpleNamespace(to_run=[a, b], done=[object()], taken=[]), stream=stream)
    progress.cell_started(a)
    progress.cell_started(b)
    for _ in range(5):
        progress.episode_done(a)
    now[0] = 10.0
    progress.cell_ended(a, SimpleNamespace(status="failed", error="Traceback ...\nModelDiverged: NaN", seconds=10.0,
                                           episodes=5))
    for _ in range(9):
        progress.episode_done(b)
    now[0] = 30.0
    progress.episode_done(b)
    progress.cell_ended(b, SimpleNamespace(status="done", error=None, seconds=75.0, episodes=10))
    progress.close()
    assert stream.getvalue().splitlines() == [
        "grid: 2 cells to run (20 episodes), 1 finished earlier and skipped",
        "[0 done, 1 running, 1 left, ETA ?] started pendulum/gp",
        "[0 done, 2 running, 0 left, ETA ?] started reacher/gp",
        "[0 done, 1 running, 0 left, 1 failed, ETA 20s] FAILED pendulum/gp after 10s: ModelDiverged: NaN",
        "[1 done, 0 running, 0 left, 1 failed, ETA 0s] finished reacher/gp in 1m15s",
    ]


def test_progress_without_a_terminal_says_how_far_a_long_cell_is(monkeypatch):
    """A log gets a line with the episodes done once LINE_EVERY_S has passed since the last line, not at every
    episode."""
    import io
    from types import SimpleNamespace

    from mbrl_mujoco.commands import bench

    now = [0.0]
    monkeypatch.setattr(bench.time, "perf_counter", lambda: now[0])
    cell = SimpleNamespace(label="reacher/concrete_dropout", episodes=50)
    stream = io.StringIO()
    progress = bench.GridProgress(SimpleNamespace(to_run=[cell], done=[], taken=[]), stream=stream)
    progress.cell_started(cell)
    for episode in range(1, 26):
        now[0] = 100.0 * episode  # an episode every 100 s: a line after episodes 6, 12, 18 and 24
        progress.episode_done(cell)
    progress.close()
    assert stream.getvalue().splitlines()[2:] == [
        f"[0 done, 1 running, 0 left, ETA {bench._duration(100.0 * (50 - k))}] {k} of 50 episodes" for k in (6, 12, 18, 24)
    ]


def test_episodes_replayed_from_a_checkpoint_do_not_count_towards_the_rate_of_the_eta(monkeypatch):
    """A cell resumed after 23 of its 50 episodes reports them again at once: the ETA is the time per episode run
    now, not per episode reported."""
    import io
    from types import SimpleNamespace

    from mbrl_mujoco.commands import bench

    now = [0.0]
    monkeypatch.setattr(bench.time, "perf_counter", lambda: now[0])
    monkeypatch.setattr(bench.GridProgress, "LINE_EVERY_S", 150.0)
    cell = SimpleNamespace(label="reacher/concrete_dropout", episodes=50)
    stream = io.StringIO()
    progress = bench.GridProgress(SimpleNamespace(to_run=[cell], done=[], taken=[]), stream=stream)
    progress.cell_started(cell)
    for _ in range(23):
        progress.episode_done(cell, replayed=True)
    for episode in (1, 2):
        now[0] = 100.0 * episode
        progress.episode_done(cell)
    progress.close()
    assert stream.getvalue().splitlines()[-1] == f"[0 done, 1 running, 0 left, ETA {bench._duration(100.0 * 25)}] 25 of 50 episodes"


def test_parse_names():
    assert parse_names("all", TASK_NAMES, "task") == list(TASK_NAMES)
    assert parse_names(" reacher , pendulum,reacher", TASK_NAMES, "task") == ["reacher", "pendulum"]


def test_bad_store_paths_fail_before_any_work(tmp_path, capsys):
    argv = lambda db: bench_args(db, "--cell-runner", "test_bench:fake_runner")  # noqa: E731
    assert cli_main(argv(tmp_path / "missing" / "r.db")) == 2
    assert f"folder {tmp_path / 'missing'} does not exist" in capsys.readouterr().err
    assert not (tmp_path / "missing").exists()

    # /proc refuses new files even to root, where permission bits would not
    assert cli_main(argv(Path("/proc") / "r.db")) == 2
    assert "is not writable" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["corrupt", "foreign", "version", "empty"])
def test_bad_store_files_are_refused_and_left_untouched(tmp_path, capsys, kind):
    db = tmp_path / "r.db"
    if kind == "corrupt":
        db.write_bytes(b"SQLite format 3\x00" + bytes(range(256)) * 8)
    elif kind == "empty":
        db.write_bytes(b"")
    elif kind == "foreign":
        with sqlite3.connect(db) as conn:
            conn.execute("CREATE TABLE runs (x)")
            conn.execute("CREATE TABLE episodes (y)")
        conn.close()
    else:
        ResultsStore(db).close()
        with sqlite3.connect(db) as conn:
            conn.execute("PRAGMA user_version = 99")
        conn.close()
    before = db.read_bytes()
    assert cli_main(bench_args(db, "--cell-runner", "test_bench:fake_runner")) == 2
    err = capsys.readouterr().err
    expected = {"corrupt": "not a results store", "empty": "empty file", "foreign": "not an mbrl-mujoco results store",
                "version": "schema version 99"}[kind]
    assert expected in err
    assert db.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.db"]  # no journal or WAL left beside it
    with pytest.raises(StoreError, match=expected):
        ResultsStore(db, readonly=True)
    assert db.read_bytes() == before


def test_bad_override_fails_before_any_work(tmp_path, capsys):
    db = tmp_path / "r.db"
    assert cli_main(bench_args(db, "--set", "planner.no_such_thing=3", "--cell-runner", "test_bench:fake_runner")) == 2
    assert "unknown setting 'planner.no_such_thing'" in capsys.readouterr().err
    assert not db.exists()


def _set_pid(store: ResultsStore, run_id: int, pid: int) -> None:
    """Make a run look written by process `pid` (its checksum resealed, as its writer would have it)."""
    from mbrl_mujoco.results import _seal

    store._conn.execute("UPDATE runs SET pid = ? WHERE id = ?", (pid, run_id))
    _seal(store._conn, "runs")


def test_a_live_writers_cell_is_taken_not_run_again(tmp_path):
    """A cell whose run a live mbrl-mujoco process is writing is another bench's: skipped, not an error; a pid
    reused by another program, or our own, is a leftover to replace."""
    db = tmp_path / "r.db"
    cell = _cells(["pendulum"], ["det_nn"])[0]
    sleep = "import time; time.sleep(30)"
    other = subprocess.Popen([sys.executable, "-c", sleep, "/home/me/mbrl-mujoco/notes.txt"], env=fake_env())
    try:
        with ResultsStore(db) as store:
            run_id = store.start_run(cell=cell.key, config=cell.config_dict, seeds=cell.seeds, config_hash=cell.config_hash)
            _set_pid(store, run_id, other.pid)
            # the other pid is a python process that mentions the project but does not run it: a reused pid
            assert grid.schedule(store, [cell]).to_run == [cell]
            _set_pid(store, run_id, os.getpid())
            assert grid.schedule(store, [cell]).to_run == [cell]  # our own pid: a leftover, not a live writer
        script = tmp_path / "bin" / "mbrl-mujoco"  # what the console script's command line looks like
        script.parent.mkdir()
        script.write_text(sleep)
        # the console script, and (with -c standing in for the module) `python -m mbrl_mujoco`
        for argv in ([sys.executable, str(script), "bench"], [sys.executable, "-c", sleep, "-m", "mbrl_mujoco"]):
            live = subprocess.Popen(argv)
            try:
                with ResultsStore(db) as store:
                    _set_pid(store, run_id, live.pid)
                    plan = grid.schedule(store, [cell])
                    assert plan.taken == [cell] and plan.to_run == []
                    with pytest.raises(CellTaken, match=f"pendulum/det_nn/mujoco/quick: pid {live.pid} on .* is "
                                                        f"running it \\(run {run_id}\\)"):
                        store.start_run(cell=cell.key, config=cell.config_dict, seeds=cell.seeds,
                                        config_hash=cell.config_hash, claim=True)
            finally:
                live.kill()
                live.wait()
    finally:
        other.kill()
        other.wait()


# -- Ray ---------------------------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # with test_ray's: one Ray at a time
def test_ray_executor_gives_the_local_table(tmp_path):
    """The real loop on a tiny grid: a local Ray cluster of 2 CPUs started here, against the local process pool."""
    pytest.importorskip("ray")
    grid_args = dict(envs="pendulum", models="det_nn,gp", episodes=3)
    local, remote = tmp_path / "local.db", tmp_path / "ray.db"
    assert cli_main(bench_args(local, "--workers", "2", "--threads", "1", **grid_args)) == 0
    head = grid.RayExecutor(None, threads=1, num_cpus=2)  # as bench starts one: on loopback only
    try:
        assert cli_main(bench_args(remote, "--executor", "ray", "--threads", "1", **grid_args)) == 0
    finally:
        head.close()
    assert episodes_of(local) == episodes_of(remote)
    tables = [_table_text(db).split("### Compute time")[0] for db in (local, remote)]
    assert "Gaussian Process" in tables[0] and tables[0] == tables[1]


def test_a_local_ray_head_binds_to_localhost_without_dashboard(monkeypatch):
    class FakeRay:
        def __init__(self, initialized):
            self.initialized, self.inits, self.shutdowns = initialized, [], 0

        def is_initialized(self):
            return self.initialized

        def init(self, **kwargs):
            self.inits.append(kwargs)

        def shutdown(self):
            self.shutdowns += 1

    for already_up in (False, True):
        fake = FakeRay(already_up)
        monkeypatch.setattr(grid, "import_ray", lambda: fake)
        executor = grid.RayExecutor(None, threads=1, num_cpus=2)
        executor.close()
        if already_up:  # a Ray found running is used as it is, and left running
            assert fake.inits == [] and fake.shutdowns == 0
        else:
            assert fake.inits == [dict(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1",
                                       log_to_driver=False)]
            assert fake.shutdowns == 1
    fake = FakeRay(False)
    grid.RayExecutor("auto").close()  # joining a cluster: no head options; close disconnects this driver
    assert fake.inits == [dict(address="auto", log_to_driver=False)] and fake.shutdowns == 1


def test_ray_missing_is_a_clear_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if not installed
    db = tmp_path / "r.db"
    assert cli_main(bench_args(db, "--executor", "ray", "--cell-runner", "test_bench:fake_runner")) == 2
    assert "pip install 'mbrl-mujoco[ray]'" in capsys.readouterr().err
    assert not db.exists()


def test_an_old_attempt_is_replaced_only_when_its_cell_starts_again(tmp_path):
    db = tmp_path / "r.db"
    cells = _cells(["pendulum", "reacher"], ["det_nn"])
    with ResultsStore(db) as store:
        old = store.start_run(cell=cells[0].key, config=cells[0].config_dict, seeds=cells[0].seeds,
                              config_hash=cells[0].config_hash)
        store.add_episode(old, list(cells[0].seeds), EpisodeEvent(0, np.zeros(2)))
        store.finish_run(old, error="FloatingPointError: diverged")
        plan = grid.schedule(store, cells)
        assert plan.to_run == cells and plan.replaces == [[old], []]

        class Stops:  # the grid is interrupted before the failed cell starts
            def run(self, cells, runner, report, claim):
                raise KeyboardInterrupt

        with pytest.raises(KeyboardInterrupt):
            grid.run_grid(store, cells, Stops(), runner=fake_runner)
        assert [r.id for r in store.runs()] == [old] and store.episode_count(old) == 2
        outcomes = grid.run_grid(store, cells, grid.InlineExecutor(1), runner=fake_runner)
        assert [o.status for o in outcomes] == ["done", "done"]
        assert old not in [r.id for r in store.runs()] and store.episode_count(old) == 0


def test_unreachable_ray_address_fails_before_any_work(tmp_path, capsys):
    pytest.importorskip("ray")
    db = tmp_path / "r.db"
    with socket.socket() as sock:  # a port that nobody listens on
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    argv = bench_args(db, "--executor", "ray", "--ray-address", f"127.0.0.1:{port}", "--cell-runner",
                      "test_bench:fake_runner")
    assert cli_main(argv) == 2
    assert f"cannot reach the Ray cluster at 127.0.0.1:{port}" in capsys.readouterr().err
    with ResultsStore(db, readonly=True) as store:
        assert store.runs() == []
    assert cli_main(argv[:-4] + ["--ray-address", "nonsense", "--cell-runner", "test_bench:fake_runner"]) == 2
    assert "is not 'auto', host:port" in capsys.readouterr().err


def test_free_cores_are_the_idle_share_within_our_cores(monkeypatch):
    assert 1 <= grid.free_cores(window=0.05) <= grid.available_cores()
    samples = iter(["cpu 100 0 0 1000 0 0 0 0 0 0\n", "cpu 150 0 0 1050 0 0 0 0 0 0\n"])  # half idle

    def stat(path, *args, **kwargs):
        import io
        return io.StringIO(next(samples))

    monkeypatch.setattr("builtins.open", stat)
    monkeypatch.setattr(grid.os, "cpu_count", lambda: 8)
    monkeypatch.setattr(grid, "available_cores", lambda: 6)
    assert grid.free_cores(window=0) == 4  # 8 cores × half idle, within our 6
    monkeypatch.setattr("builtins.open", lambda *a, **k: (_ for _ in ()).throw(OSError("no /proc")))
    monkeypatch.setattr(grid.os, "getloadavg", lambda: (5.5, 0, 0))
    assert grid.free_cores(window=0) == 1  # without /proc: 6 cores less a load of 5.5, at least 1


# ---------------------------------------------------------------------------------------------------------------
# The grid's cost, estimated before it starts


def test_cost_estimate_scales_with_the_work():
    from mbrl_mujoco.profiles import cost_estimate, resolve_config

    def cost(env, model, **kw):
        profile = kw.pop("profile", "paper")
        return cost_estimate(resolve_config(env, model, profile=profile, device="cpu", **{"seeds": (0,), **kw}))

    assert cost("pendulum", "det_nn", episodes=1) == 0  # the first episode is random: nothing planned or fitted
    for model in ("det_nn", "concrete_dropout", "gp", "oracle"):  # a resumed run costs what its first part did not
        config = resolve_config("reacher", model, profile="paper", device="cpu", seeds=(0,))
        done = cost_estimate(replace(config, episodes=20))
        assert cost_estimate(config, start=20) == pytest.approx(cost_estimate(config) - done)
        assert cost_estimate(config, start=config.episodes) == 0
    one, five = cost("pendulum", "det_ensemble"), cost("pendulum", "det_ensemble", seeds=range(5))
    assert 1.5 < five / one < 5  # seeds in lockstep share each call's fixed cost
    assert cost("pendulum", "gp", overrides={"model.gp_kernel": "per_output"}) > 2 * cost("pendulum", "gp")
    assert cost("half_cheetah", "concrete_dropout", seeds=range(5)) > 100 * 3600  # hundreds of core-hours on a CPU
    assert cost("half_cheetah", "oracle", backend="pybullet") > 2.5 * cost("half_cheetah", "oracle")  # Bullet's rollouts
    quick = sum(cost(env, model, profile="quick", seeds=range(5)) for env in TASK_NAMES for model in MODEL_NAMES)
    assert quick < 3600, "the README's first command, the quick grid, must start without --yes"
    per_row = cost("pendulum", "concrete_dropout")
    assert per_row > 2 * cost("pendulum", "concrete_dropout", overrides={"model.dropout_masks": "per_pass"})
    # CEM shares the N sequences among its 5 rounds, each a rollout with its own fixed cost
    assert cost("pendulum", "det_nn", overrides={"planner.name": "cem"}) > 1.5 * cost("pendulum", "det_nn")


@pytest.mark.parametrize("model", ["det_nn", "det_ensemble", "concrete_dropout", "prob_ensemble"])
def test_neural_flops_of_a_model_call_are_what_torch_counts(model):
    """`neural_flops`'s planning, per model call, against torch's own count of one prediction of N sequences for
    S = 2 seeds, from a model built and fitted as the loop does (with its variances: the upper bound it counts)."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from mbrl_mujoco.models import model_class
    from mbrl_mujoco.profiles import neural_flops, resolve_config
    from mbrl_mujoco.tasks import get_task

    config = resolve_config("pendulum", model, profile="quick", device="cpu", seeds=(0, 1), episodes=3)
    task = get_task("pendulum")
    d, a = task.obs_dim, task.act_dim
    net = model_class(model).for_task(task, config=config.model, capacity=config.buffer_size,
                                      generators=[torch.Generator().manual_seed(s) for s in config.seeds])
    g = torch.Generator().manual_seed(0)
    net.fit(torch.randn(2, 64, d + a, generator=g), torch.randn(2, 64, d, generator=g))
    with FlopCounterMode(display=False) as counter:
        net.predict(torch.zeros(2, config.planner.n_sequences, d + a))
    calls = (config.episodes - 1) * task.horizon * config.planner.horizon
    planning, training = neural_flops(config)
    assert planning / calls == counter.get_total_flops()
    assert neural_flops(config, start=2)[0] == planning / 2 and 0 < neural_flops(config, start=2)[1] < training


def test_the_cost_estimate_is_near_the_time_the_committed_cells_took():
    from mbrl_mujoco.config import config_from_dict
    from mbrl_mujoco.profiles import cost_estimate

    ratios = []
    for path in sorted((REPO / "results").glob("*/results.db")):
        with ResultsStore(path, readonly=True) as store:
            ratios += [(run.time_planning + run.time_training) / cost_estimate(config_from_dict(run.config))
                       for run in store.runs(status="done")]
    ratios = np.array(ratios)
    assert len(ratios) > 100
    assert 0.7 < np.median(ratios) < 1.5
    assert np.mean((0.6 < ratios) & (ratios < 3)) > 0.95, "the band bench prints beside its estimate"


def test_a_grid_above_the_threshold_needs_yes_and_nothing_is_created(tmp_path, capsys):
    db = tmp_path / "r.db"
    assert cli_main(["bench", "--results", str(db), "--envs", "hopper", "--models", "concrete_dropout",
                     "--cell-runner", "test_bench:fake_runner"]) == 2
    err = capsys.readouterr().err
    assert "estimated at" in err and "core-hours" in err and "--yes" in err
    assert not db.exists()
    assert cli_main(bench_args(db, "--workers", "0", "--cell-runner", "test_bench:fake_runner", "--yes",
                               "--profile", "paper", "--episodes", "3")) == 0
    assert "estimated work" in capsys.readouterr().err


def test_the_estimate_counts_only_the_cells_left_to_run(tmp_path, capsys, monkeypatch):
    from mbrl_mujoco.commands import bench

    db = tmp_path / "r.db"
    args = bench_args(db, "--workers", "0", "--cell-runner", "test_bench:fake_runner", envs="pendulum",
                      models="det_nn", episodes=40)
    monkeypatch.setattr(bench, "ASK_ABOVE_CORE_HOURS", 1e-4)
    assert cli_main(args) == 2  # above the (lowered) threshold
    assert cli_main([*args, "--yes"]) == 0
    capsys.readouterr()
    assert cli_main(args) == 0  # done: nothing left to run, so nothing to ask
    assert "estimated work 0.0 core-hours" in capsys.readouterr().err


def test_a_dry_run_lists_the_cells_left_with_their_estimates_and_runs_nothing(tmp_path, capsys):
    from mbrl_mujoco.profiles import cost_estimate

    db = tmp_path / "r.db"
    args = bench_args(db, "--workers", "0", "--cell-runner", "test_bench:fake_runner", episodes=300)
    assert cli_main([*args, "--dry-run"]) == 0
    assert not db.exists()  # nothing made for a dry run
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines[:-1]] == ["pendulum/det_nn", "pendulum/oracle", "reacher/det_nn",
                                                        "reacher/oracle"]
    assert all("seeds 0,1" in line and "300 episodes" in line for line in lines[:-1])
    assert lines[-1].startswith("bench: would run 4 cells") and "0 finished earlier" in lines[-1]

    assert cli_main(bench_args(db, "--workers", "0", "--cell-runner", "test_bench:fake_runner", envs="pendulum",
                               episodes=300)) == 0
    before = episodes_of(db)
    capsys.readouterr()
    assert cli_main([*args, "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines[:-1]] == ["reacher/det_nn", "reacher/oracle"]
    hours = [cost_estimate(cell.config) / 3600 for cell in _cells(["reacher"], ["det_nn", "oracle"], 300)]
    assert min(hours) > 0.01
    assert [line.split()[-2] for line in lines[:-1]] == [f"{h:.2f}" for h in hours]
    assert f"estimated at {sum(hours):.1f} core-hours" in lines[-1] and "2 finished earlier" in lines[-1]
    assert episodes_of(db) == before  # ran nothing
