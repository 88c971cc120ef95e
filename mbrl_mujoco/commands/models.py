"""`mbrl-mujoco models`: the models and their settings under each profile, per task."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

from mbrl_mujoco.config import PROFILES, config_to_dict, override_keys
from mbrl_mujoco.names import MODEL_NAMES
from mbrl_mujoco.tasks import TASK_NAMES, get_task

if TYPE_CHECKING:
    from mbrl_mujoco.config import RunConfig

HELP = "List the models with their settings for each profile (and the keys `run --set` accepts)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", choices=(*PROFILES, "all"), default="all", help="profile to show (default all)")
    parser.add_argument("--env", choices=(*TASK_NAMES, "all"), default="all", metavar="ENV", help="task (default all)")
    parser.add_argument("--model", choices=(*MODEL_NAMES, "all"), default="all", metavar="MODEL", help="model (default all)")
    parser.add_argument("--format", choices=("table", "json"), default="table", help="output format (default table)")
    parser.add_argument("--keys", action="store_true", help="list the keys `run --set KEY=VALUE` accepts, and stop")


def _summary(model: str) -> str:
    """The first paragraph of the model class's docstring, on one line."""
    from mbrl_mujoco.models import model_class

    paragraph = (model_class(model).__doc__ or "").strip().split("\n\n")[0]
    return " ".join(line.strip() for line in paragraph.splitlines())


def _row(config: RunConfig) -> dict[str, str]:
    m, p = config.model, config.planner
    uses_width = bool(m.hidden)
    return {
        "profile": config.profile,
        "env": config.env,
        "model": m.name,
        "hidden": "×".join(map(str, m.hidden)) if uses_width else "–",
        "E": str(m.members) if m.members > 1 else "–",
        "T": str(m.mc_samples) if m.name == "concrete_dropout" else "–",
        "gp": m.gp_mode if m.name == "gp" else "–",
        "epochs": str(m.train.max_epochs) if m.name not in ("gp", "oracle") else "–",
        "N": str(p.n_sequences),
        "H": str(p.horizon),
        "ε": str(p.epsilon),
        "IG": str(p.n_explore_candidates),
        "episodes": str(config.episodes),
        "steps": str(config.episode_steps or get_task(config.env).horizon),
        "buffer": str(config.buffer_size),
    }


def keys() -> list[str]:
    """The `--set` keys, a string option's values beside it (the authors' first), then each task's own options
    (`task_options.<name>`) with their defaults, per variant."""
    from mbrl_mujoco.config import CHOICES
    from mbrl_mujoco.profiles import task_option_defaults
    from mbrl_mujoco.tasks import task_variants

    lines = [f"{key}  ({' | '.join(CHOICES[key])})" if key in CHOICES else key for key in override_keys()]
    lines += ["", "task_options.<name> per task and variant (the class's defaults; both profiles take the paper "
              "variant and the authors' task options, config.AUTHORS_TASK_OPTIONS):"]
    for env in TASK_NAMES:
        for variant in task_variants(env):
            options = {**task_option_defaults(env, variant), "variant": variant}
            lines.append(f"  {env} ({variant}): " + ", ".join(f"{k}={v}" for k, v in options.items()))
    return lines


def main(args: argparse.Namespace) -> int:
    from mbrl_mujoco.profiles import resolve_config

    if args.keys:
        print("\n".join(keys()))
        return 0
    profiles = PROFILES if args.profile == "all" else (args.profile,)
    envs = TASK_NAMES if args.env == "all" else (args.env,)
    models = MODEL_NAMES if args.model == "all" else (args.model,)
    configs = [
        resolve_config(env, model, profile=profile, seeds=(0,), device="cpu")
        for profile in profiles
        for env in envs
        for model in models
    ]
    if args.format == "json":
        out = []
        for config in configs:
            d = config_to_dict(config)
            out.append({"profile": config.profile, "env": config.env, "model": d["model"], "planner": d["planner"],
                        "episodes": config.episodes, "episode_steps": config.episode_steps or get_task(config.env).horizon,
                        "buffer_size": config.buffer_size})
        print(json.dumps(out, indent=2))
        return 0
    for model in models:
        print(f"{model:18s} {_summary(model)}")
    print()
    rows = [_row(c) for c in configs]
    header = list(rows[0])
    widths = [max(len(h), *(len(r[h]) for r in rows)) for h in header]
    print("  ".join(h.ljust(w) for h, w in zip(header, widths)))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print("  ".join(r[h].ljust(w) for h, w in zip(header, widths)))
    return 0
