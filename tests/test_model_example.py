"""The model example of "Your own model, task and planner" (docs/your-own.md), taken from the page itself: it keeps
the model contract, and a name that is not module:Class is one clear error. tests/test_docs.py runs the page's
commands with it, from the folder holding it, uninstalled."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from mbrl_mujoco.testing import check_model

PAGE = Path(__file__).resolve().parent.parent / "docs" / "your-own.md"
CLI = shutil.which("mbrl-mujoco", path=str(Path(sys.executable).parent)) or shutil.which("mbrl-mujoco")
SMALL = ["--profile", "quick", "--episodes", "2", "--set", "planner.n_sequences=20", "--set", "planner.horizon=4",
         "--threads", "1"]


def page_example() -> str:
    """The first python block of the page's section "Your own model"."""
    section = PAGE.read_text().split("## Your own model", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.DOTALL)[1]


@pytest.fixture
def folder(tmp_path) -> Path:
    """A folder holding the page's model as mypkg/ridge.py, as a newcomer would save it."""
    (tmp_path / "mypkg").mkdir()
    (tmp_path / "mypkg" / "__init__.py").write_text("")
    (tmp_path / "mypkg" / "ridge.py").write_text(page_example())
    return tmp_path


def cli(folder: Path, *args: str) -> subprocess.CompletedProcess:
    """The installed `mbrl-mujoco` run in `folder`, with no PYTHONPATH: the console script's own sys.path does not
    hold the current folder, as on a newcomer's machine."""
    assert CLI, "the mbrl-mujoco console script is not installed beside this python"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([CLI, *args], cwd=folder, env=env, capture_output=True, text=True, timeout=300)


def test_the_page_model_keeps_the_contract(folder, monkeypatch):
    monkeypatch.syspath_prepend(str(folder))
    check_model("mypkg.ridge:Ridge")


@pytest.mark.parametrize("flag, name", [("--model", ".ridge:Ridge"), ("--model", "..:Ridge"),
                                        ("--env", ".point_mass:PointMass"), ("--model", "mypkg.ridge:")])
def test_a_relative_or_incomplete_name_is_one_clear_error(folder, flag, name):
    other = {"--model": ("--env", "pendulum"), "--env": ("--model", "det_nn")}[flag]
    done = cli(folder, "run", flag, name, *other, "--no-store", *SMALL)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert f"{name!r}" in done.stderr and "is not module:Class" in done.stderr and "mypkg.ridge:Ridge" in done.stderr
