"""`mbrl-mujoco tasks`: the task suite as a table (the paper's Tables 2 and 3) or as JSON."""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING

from mbrl_mujoco.commands import markdown_table
from mbrl_mujoco.config import PROFILES
from mbrl_mujoco.tasks import get_task, task_names

if TYPE_CHECKING:
    from mbrl_mujoco.tasks import Task

HELP = ("List the tasks as a profile runs them: variant, observation and action sizes, action box, dt, horizon, "
        "episodes, the paper's reward.")

_COLUMNS = {  # JSON field -> table heading
    "name": "task",
    "variant": "variant",
    "gym_id": "gymnasium id",
    "obs_dim": "obs",
    "act_dim": "act",
    "act_low": "act box",  # one table column for act_low and act_high
    "dt": "dt",
    "horizon": "horizon",
    "episodes": "episodes",
    "reward_formula": "reward r(s, a)",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--format", choices=("table", "json"), default="table", help="a markdown table (default) or JSON"
    )
    parser.add_argument("--profile", choices=PROFILES, default="paper",
                        help="list the tasks as this profile runs them (default: paper)")


def describe(task: Task, episode_steps: int | None = None) -> dict:
    """One task's row: the fields of `_COLUMNS`, `act_high` beside `act_low`, the observation's names, and the
    control steps of an episode (`episode_steps`, default the task's horizon)."""
    return {
        "name": task.name,
        "variant": task.variant,
        "gym_id": task.gym_id,
        "obs_dim": task.obs_dim,
        "act_dim": task.act_dim,
        "act_low": task.act_low.tolist(),
        "act_high": task.act_high.tolist(),
        "dt": round(task.dt, 12),  # 0.02 × 2 is 0.04000000000000001 in floating point
        "horizon": task.horizon,
        "episodes": task.episodes,
        "reward_formula": task.reward_formula,
        "obs_names": list(task.obs_names),
        "episode_steps": episode_steps or task.horizon,
    }


def _box_text(low: list[float], high: list[float]) -> str:
    if len(set(low)) == 1 and len(set(high)) == 1:  # the same interval on every action dimension
        return f"[{low[0]:g}, {high[0]:g}]" + (f"^{len(low)}" if len(low) > 1 else "")
    return " × ".join(f"[{lo:g}, {hi:g}]" for lo, hi in zip(low, high))


def _table(rows: list[dict]) -> str:
    cells = []
    for row in rows:
        text = {k: "–" if v is None else str(v) for k, v in row.items()}
        text |= {"dt": f"{row['dt']:g}", "act_low": _box_text(row["act_low"], row["act_high"])}
        cells.append([text[k] for k in _COLUMNS])
    return "\n".join(markdown_table(list(_COLUMNS.values()), cells))


def main(args: argparse.Namespace) -> int:
    from mbrl_mujoco.profiles import resolve_config

    rows, failed = [], []
    for name in task_names():  # the built-in tasks, then the installed plugins
        try:
            config = resolve_config(name, "oracle", profile=args.profile, seeds=(0,), device="cpu")
            rows.append(describe(get_task(name, **config.task_options), config.episode_steps))
        except Exception as err:  # noqa: BLE001  one broken task is reported, the others still listed
            failed.append(name)
            print(f"mbrl-mujoco tasks: task {name!r} could not be loaded: {err!r}", file=sys.stderr)
    print(json.dumps(rows, indent=2, ensure_ascii=False) if args.format == "json" else _table(rows))
    return 1 if failed else 0
