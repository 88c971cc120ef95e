"""The README's "Benchmark your own model" example, taken from the README itself: it keeps the model contract, and
it runs as the README says, from the folder holding it, uninstalled."""

from __future__ import annotations

import os
import re
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from mbrl_mujoco.testing import check_model

README = Path(__file__).resolve().parent.parent / "README.md"
CLI = shutil.which("mbrl-mujoco", path=str(Path(sys.executable).parent)) or shutil.which("mbrl-mujoco")
SMALL = ["--profile", "quick", "--episodes", "2", "--set", "planner.n_sequences=20", "--set", "planner.horizon=4",
         "--threads", "1"]


def readme_example() -> str:
    """The first python block of the README's section "Benchmark your own model"."""
    section = README.read_text().split("### Benchmark your own model", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.DOTALL)[1]


@pytest.fixture
def folder(tmp_path) -> Path:
    """A folder holding the README's model as mypkg/ridge.py, as a newcomer would save it."""
    (tmp_path / "mypkg").mkdir()
    (tmp_path / "mypkg" / "__init__.py").write_text("")
    (tmp_path / "mypkg" / "ridge.py").write_text(readme_example())
    return tmp_path


def cli(folder: Path, *args: str) -> subprocess.CompletedProcess:
    """The installed `mbrl-mujoco` run in `folder`, with no PYTHONPATH: the console script's own sys.path does not
    hold the current folder, as on a newcomer's machine."""
    assert CLI, "the mbrl-mujoco console script is not installed beside this python"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([CLI, *args], cwd=folder, env=env, capture_output=True, text=True, timeout=300)


def test_the_readme_model_keeps_the_contract(folder, monkeypatch):
    monkeypatch.syspath_prepend(str(folder))
    check_model("mypkg.ridge:Ridge")


def test_the_readme_command_runs_the_model_from_its_folder(folder):
    done = cli(folder, "run", "--model", "mypkg.ridge:Ridge", "--env", "pendulum", "--n-seeds", "1", "--no-store",
               "--no-progress", *SMALL)
    assert done.returncode == 0, done.stderr
    assert "Ridge" in done.stdout


def test_bench_workers_find_the_model_in_the_folder(folder):
    db = folder / "results.db"
    done = cli(folder, "bench", "--models", "mypkg.ridge:Ridge", "--envs", "pendulum", "--seeds", "0",
               "--workers", "1", "--results", str(db), *SMALL)
    assert done.returncode == 0, done.stderr + done.stdout
    with sqlite3.connect(f"{db.as_uri()}?mode=ro", uri=True) as conn:
        assert conn.execute("SELECT model, status FROM runs").fetchall() == [("mypkg.ridge:Ridge", "done")]


@pytest.mark.parametrize("flag, name", [("--model", ".ridge:Ridge"), ("--model", "..:Ridge"),
                                        ("--env", ".point_mass:PointMass"), ("--model", "mypkg.ridge:")])
def test_a_relative_or_incomplete_name_is_one_clear_error(folder, flag, name):
    other = {"--model": ("--env", "pendulum"), "--env": ("--model", "det_nn")}[flag]
    done = cli(folder, "run", flag, name, *other, "--no-store", *SMALL)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert f"{name!r}" in done.stderr and "is not module:Class" in done.stderr and "mypkg.ridge:Ridge" in done.stderr
