"""bench's checkpoints under faults and bad input: a full disk, a hostile file, a flipped bit, a folder that is not
one. Every run here is the real loop on a tiny quick-profile cell, in the bench process (--workers 0)."""

from __future__ import annotations

import errno
import pickle
import sqlite3
from pathlib import Path

import pytest

import mbrl_mujoco.loop as loop
import mbrl_mujoco.results as results
from mbrl_mujoco.cli import main as cli_main
from test_bench import episodes_of, runs_of

SMALL = ("--set", "planner.n_sequences=30", "--set", "planner.horizon=5")


pytestmark = pytest.mark.usefixtures("restore_threads")


def bench(db: Path, *extra: str, models="det_nn", episodes=3) -> list[str]:
    return ["bench", "--envs", "pendulum", "--models", models, "--n-seeds", "2", "--profile", "quick",
            "--device", "cpu", "--set", f"episodes={episodes}", *SMALL, "--workers", "0", "--threads", "1",
            "--results", str(db), *extra]


def folder_of(db: Path) -> Path:
    return db.with_name(db.name + ".checkpoints")


def interrupted_after_first_episode(db: Path, monkeypatch, **options) -> Path:
    """Run bench until its second checkpoint is due, then Ctrl-C; the one checkpoint file (1 episode) it left."""
    real_save = loop.Checkpoint.save

    def save(self, state):
        if state["episodes"] > 1:
            raise KeyboardInterrupt
        return real_save(self, state)

    with monkeypatch.context() as patch:
        patch.setattr(loop.Checkpoint, "save", save)
        assert cli_main(bench(db, **options)) == 130
    [file] = folder_of(db).glob("*.1.pt")
    return file


def test_a_flipped_bit_in_a_checkpoint_gives_a_warning_a_fresh_start_and_the_uninterrupted_table(tmp_path, monkeypatch,
                                                                                                 capsys):
    clean, db = tmp_path / "clean.db", tmp_path / "r.db"
    assert cli_main(bench(clean)) == 0
    file = interrupted_after_first_episode(db, monkeypatch)
    data = bytearray(file.read_bytes())
    data[len(data) // 2] ^= 0x10
    file.write_bytes(bytes(data))
    capsys.readouterr()
    assert cli_main(bench(db)) == 0
    err = capsys.readouterr().err
    assert f"checkpoint {file} is not used: its bytes are not those the results store recorded" in err
    assert episodes_of(db) == episodes_of(clean)
    assert file.with_name(file.name + ".set-aside").exists()


def test_an_interrupted_cell_resumes_from_the_checkpoint_the_store_recorded(tmp_path, monkeypatch, capsys):
    clean, db = tmp_path / "clean.db", tmp_path / "r.db"
    assert cli_main(bench(clean)) == 0
    interrupted_after_first_episode(db, monkeypatch)
    with sqlite3.connect(db) as conn:
        [(episodes,)] = conn.execute("SELECT episodes FROM checkpoints").fetchall()
    assert episodes == 1
    assert cli_main(bench(db, "--dry-run")) == 0
    assert "(1 in its checkpoint)" in capsys.readouterr().out
    assert cli_main(bench(db)) == 0
    assert "is not used" not in capsys.readouterr().err
    assert episodes_of(db) == episodes_of(clean)
    assert not list(folder_of(db).iterdir())


@pytest.mark.parametrize("fault", ["another revision", "file missing"])
def test_a_recorded_checkpoint_that_cannot_resume_stops_bench_with_nothing_lost_until_start_over(
        tmp_path, monkeypatch, capsys, fault):
    """An upgrade between a stop and its resume, or a checkpoint file lost (a machine that went down): bench says
    why the cell would start over and starts nothing (the stored episode and the files stay), and --start-over runs
    the cell again from its first episode."""
    clean, db = tmp_path / "clean.db", tmp_path / "r.db"
    assert cli_main(bench(clean)) == 0
    file = interrupted_after_first_episode(db, monkeypatch)
    stored = episodes_of(db)
    if fault == "another revision":
        why = f"its checkpoint after episode 1 is of code revision {results.git_revision() or 'unknown'}"
        monkeypatch.setattr(results, "git_revision", lambda: "f00dcafe")
        reason_at_start = f"checkpoint {file} is not used: it belongs to another configuration or code revision"
    else:
        why = f"its checkpoint after episode 1, which the store records, is missing from {folder_of(db)}"
        file.unlink()
        reason_at_start = ""
    files = sorted(folder_of(db).iterdir())
    capsys.readouterr()
    assert cli_main(bench(db, "--dry-run")) == 0
    assert f"(starts over: {why}; bench refuses without --start-over)" in capsys.readouterr().out
    assert cli_main(bench(db)) == 2
    err = capsys.readouterr().err
    assert f"pendulum/det_nn seeds 0,1: {why}" in err
    assert f"git checkout -- {db} {db}.checkpoints" in err and "add --start-over" in err
    assert episodes_of(db) == stored and sorted(folder_of(db).iterdir()) == files
    assert cli_main(bench(db, "--start-over")) == 0
    assert reason_at_start in capsys.readouterr().err
    assert episodes_of(db) == episodes_of(clean)


class Payload:
    """Unpickling it creates `marker`: what a checkpoint whose `__reduce__` calls os.system(...) would do."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def test_a_malicious_checkpoint_executes_nothing_in_a_dry_run_or_a_run(tmp_path, monkeypatch, capsys):
    db = tmp_path / "r.db"
    file = interrupted_after_first_episode(db, monkeypatch)
    name = file.name.removesuffix(".1.pt")
    marker = tmp_path / "it ran"
    hostile = pickle.dumps({"format": 1, "key": "x", "episodes": 1, "model": Payload(marker)})
    (folder_of(db) / f"{name}.pkl").write_bytes(hostile)  # as an earlier release named its pickles
    file.write_bytes(hostile)  # and in place of the recorded checkpoint
    assert cli_main(bench(db, "--dry-run")) == 0
    assert "0 in its checkpoint" not in capsys.readouterr().out and not marker.exists()
    assert cli_main(bench(db)) == 0
    err = capsys.readouterr().err
    assert not marker.exists()
    assert f"{name}.pkl is not used: it is a pickle of an earlier release, which is never read" in err
    assert f"{file} is not used: its bytes are not those the results store recorded" in err


def test_a_full_disk_at_a_checkpoint_stops_the_grid_with_the_episode_stored_and_no_partial_file(tmp_path, monkeypatch,
                                                                                                capsys):
    """The probe's tmpfs of 1100 KiB, played by a write that fills the disk half-way through the second checkpoint;
    the rerun, with room, goes on from the first and stores what an uninterrupted bench stores."""
    clean, db = tmp_path / "clean.db", tmp_path / "r.db"
    assert cli_main(bench(clean, models="det_nn,gp")) == 0
    real_write, writes = loop._write_file, []

    def fills_up(path, data):
        writes.append(path)
        if len(writes) == 2:
            path.write_bytes(data[: len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        real_write(path, data)

    with monkeypatch.context() as patch:
        patch.setattr(loop, "_write_file", fills_up)
        capsys.readouterr()
        assert cli_main(bench(db, models="det_nn,gp")) == 1
    err = capsys.readouterr().err
    assert f"mbrl-mujoco bench: error: pendulum/det_nn: a checkpoint could not be written ({folder_of(db)}/" in err
    assert "the disk is full (No space left on device); free some space and run the same command again" in err
    assert "FAILED" not in err and "Traceback" not in err
    assert [(env, model, episode) for env, model, seed, episode, _ in episodes_of(db) if seed == 0] == [
        ("pendulum", "det_nn", 0), ("pendulum", "det_nn", 1)]  # the episode whose checkpoint failed is stored
    assert [row[2] for row in runs_of(db)] == ["det_nn"]  # the grid stopped: gp never started
    assert not list(folder_of(db).glob("*.part"))
    assert cli_main(bench(db, models="det_nn,gp")) == 0
    assert episodes_of(db) == episodes_of(clean)


def test_a_file_where_the_checkpoint_folder_goes_is_refused_before_any_work(tmp_path, capsys):
    db = tmp_path / "s.db"
    folder_of(db).write_text("")
    assert cli_main(bench(db)) == 2
    err = capsys.readouterr().err
    assert err.strip() == (f"mbrl-mujoco bench: error: {folder_of(db)} is not a folder, and bench keeps its "
                           "checkpoints there; move it away")
    assert not db.exists()
