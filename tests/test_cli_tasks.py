"""`mbrl-mujoco tasks`: the task table and its JSON form."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from mbrl_mujoco.cli import main
from mbrl_mujoco.tasks import TASK_NAMES, get_task

FIELDS = {"name", "variant", "gym_id", "obs_dim", "act_dim", "act_low", "act_high", "dt", "horizon", "episodes",
          "reward_formula", "obs_names", "episode_steps"}


def test_table_names_every_task(capsys):
    assert main(["tasks"]) == 0
    out = capsys.readouterr().out
    lines = out.strip().splitlines()
    assert lines[0].startswith("| task") and set(lines[1]) <= {"|", "-", " "}
    rows = {line.split("|")[1].strip(): line for line in lines[2:]}
    assert set(rows) == set(TASK_NAMES)
    pendulum = [cell.strip() for cell in rows["pendulum"].split("|")[1:-1]]
    assert pendulum[1:9] == ["paper", "mbrl_mujoco/PendulumPaper-v0", "3", "1", "[-2, 2]", "0.05", "200", "50"]


def test_json_has_the_fields_and_the_tasks_values(capsys):
    assert main(["tasks", "--format", "json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [row["name"] for row in rows] == list(TASK_NAMES)
    for row in rows:
        assert set(row) == FIELDS
        task = get_task(row["name"], **({"variant": "paper"} if row["variant"] == "paper" else {}))
        assert row["obs_names"] == list(task.obs_names) and row["episode_steps"] == task.horizon
        assert (row["obs_dim"], row["act_dim"], row["horizon"], row["episodes"]) == (
            task.obs_dim, task.act_dim, task.horizon, task.episodes,
        )  # fmt: skip
        assert row["act_low"] == task.act_low.tolist() and row["act_high"] == task.act_high.tolist()
        assert row["dt"] == pytest.approx(task.dt, rel=1e-12) and row["reward_formula"] == task.reward_formula


def test_each_profile_lists_the_variants_and_episode_lengths_it_runs(capsys):
    from mbrl_mujoco.tasks import task_variants

    for profile in ("paper", "quick"):
        assert main(["tasks", "--profile", profile, "--format", "json"]) == 0
        rows = {row["name"]: row for row in json.loads(capsys.readouterr().out)}
        for name, row in rows.items():
            assert row["variant"] == ("paper" if "paper" in task_variants(name) else "gymnasium")
    assert rows["pendulum"]["gym_id"] == "mbrl_mujoco/PendulumPaper-v0"
    assert rows["hopper"]["episode_steps"] == 150 and rows["pendulum"]["episode_steps"] == 200  # quick


def test_real_command_line():
    result = subprocess.run(
        [sys.executable, "-m", "mbrl_mujoco", "tasks", "--format", "json"], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert {row["name"] for row in json.loads(result.stdout)} == set(TASK_NAMES)


def test_bad_format_is_rejected(capsys):
    with pytest.raises(SystemExit):
        main(["tasks", "--format", "yaml"])
    assert "invalid choice: 'yaml'" in capsys.readouterr().err


def test_a_task_that_fails_to_load_is_named_and_the_others_still_listed(capsys, monkeypatch):
    import mbrl_mujoco.commands.tasks as tasks_command

    def load(name, **options):
        if name == "hopper":
            raise ValueError("broken MJCF")
        return get_task(name, **options)

    monkeypatch.setattr(tasks_command, "get_task", load)
    assert main(["tasks", "--format", "json"]) == 1
    out = capsys.readouterr()
    assert [row["name"] for row in json.loads(out.out)] == [n for n in TASK_NAMES if n != "hopper"]
    assert "task 'hopper' could not be loaded: ValueError('broken MJCF')" in out.err


def test_markdown_table_aligns_printed_columns():
    from mbrl_mujoco.commands import markdown_table

    lines = markdown_table(["a", "reward"], [["θ̇", "-1"], ["xy", "-10.5"]])  # θ̇ is θ and a combining dot
    assert lines == ["| a  | reward |", "| -- | ------ |", "| θ̇  | -1     |", "| xy | -10.5  |"]


@pytest.mark.parametrize("command", [["models"], ["tasks"]])
def test_a_reader_that_stops_early_gets_no_traceback(command):
    """`mbrl-mujoco models | head -1`: the listing stops quietly with the shell's SIGPIPE status."""
    process = subprocess.Popen([sys.executable, "-m", "mbrl_mujoco", *command], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, bufsize=0)
    process.stdout.close()  # the reader goes away before the first line (the command takes a second to import)
    stderr = process.stderr.read().decode()
    assert process.wait(timeout=120) == 141 and "Traceback" not in stderr, stderr
