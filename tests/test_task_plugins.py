"""A task from outside the package: `--env module:Class` (or an entry point of `mbrl_mujoco.tasks`) runs through
`run`, `bench` and `table` like a built-in one, its MJCF beside its own module."""

from __future__ import annotations

from pathlib import Path  # noqa: F401  a class that is no Task, named as test_task_plugins:Path

import pytest

from mbrl_mujoco.cli import main as cli_main
from mbrl_mujoco.profiles import resolve_config
from mbrl_mujoco.results import ResultsStore
from mbrl_mujoco.tasks import get_task
from mbrl_mujoco.tasks.pendulum import Pendulum

SHORT = "test_task_plugins:ShortPendulum"


class ShortPendulum(Pendulum):
    """Pendulum-v1 over 40 steps: the built-in task's physics and reward (its MJCF found beside the class that
    names it), a plugin's own name, horizon and episodes."""

    name = "short_pendulum"
    horizon = 40
    episodes = 3
    model_width = (1, 16)


def test_a_plugin_task_is_built_and_profiled_with_its_own_metadata():
    task = get_task(SHORT)
    assert task.horizon == 40 and task.model.nq == 1  # the pendulum's MJCF, beside tasks/pendulum.py
    paper = resolve_config(SHORT, "det_nn", profile="paper", seeds=[0])
    assert paper.episodes == 3 and paper.model.hidden == (16,)
    assert resolve_config(SHORT, "det_nn", profile="quick", seeds=[0]).model.hidden == (64, 64)


def test_a_plugin_task_runs_and_shows_in_the_table(tmp_path, capsys):
    db = tmp_path / "r.db"
    argv = ["run", "--env", SHORT, "--model", "det_nn", "--profile", "quick", "--episodes", "2", "--n-seeds", "2",
            "--set", "planner.n_sequences=20", "--set", "planner.horizon=4", "--no-progress", "--threads", "1",
            "--results", str(db)]
    assert cli_main(argv) == 0
    with ResultsStore(db, readonly=True) as store:
        (run,) = store.runs()
        assert run.env == SHORT and store.episodes(run.id).returns.shape == (2, 2)
    capsys.readouterr()
    assert cli_main(["table", "--results", str(db)]) == 0
    out = capsys.readouterr().out
    assert f"| Model | {SHORT} |" in out and "| Deterministic NN · episodes=2 · planner.n_sequences=20" in out


@pytest.mark.parametrize("env, message", [
    ("no_such_module:Task", "task 'no_such_module:Task' (no_such_module:Task) cannot be loaded"),
    ("test_task_plugins:Path", "is not a subclass of mbrl_mujoco.tasks.Task"),
    ("walker", "unknown task 'walker'; valid tasks: pendulum"),
])
def test_a_bad_task_is_refused_by_name_before_any_work(tmp_path, capsys, env, message):
    db = tmp_path / "r.db"
    with pytest.raises(SystemExit) as exit_:
        cli_main(["run", "--env", env, "--model", "det_nn", "--results", str(db)])
    assert exit_.value.code == 2 and message in capsys.readouterr().err
    assert not db.exists()
    assert cli_main(["bench", "--envs", env, "--models", "det_nn", "--results", str(db)]) == 2
    assert message in capsys.readouterr().err and not db.exists()


def test_an_installed_plugin_task_is_listed_by_the_tasks_command(installed_entry_points, capsys):
    import json

    from mbrl_mujoco.tasks import ENTRY_POINTS

    installed_entry_points(ENTRY_POINTS, {"short": SHORT})
    assert cli_main(["tasks", "--format", "json"]) == 0
    rows = {row["name"]: row for row in json.loads(capsys.readouterr().out)}
    assert rows["short_pendulum"]["horizon"] == 40 and rows["short_pendulum"]["episodes"] == 3
    assert cli_main(["tasks"]) == 0
    assert "short_pendulum" in capsys.readouterr().out
