"""The command line: `mbrl-mujoco SUBCOMMAND ...`, one module per subcommand in mbrl_mujoco.commands."""

from __future__ import annotations

import argparse
import sys
from importlib import import_module

# subcommand -> module in mbrl_mujoco.commands; each module has HELP, add_arguments(parser), main(args) -> int.
COMMANDS = {
    "tasks": "tasks",
    "models": "models",
    "run": "run",
    "bench": "bench",
    "table": "table",
    "plot": "plot",
    "crosscheck": "crosscheck",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mbrl-mujoco",
        description="Which dynamics model should I trust? The 'Which Model to Trust' MBRL benchmark on MuJoCo.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        try:
            module = import_module(f"mbrl_mujoco.commands.{module_name}")
        except ModuleNotFoundError as err:
            if err.name != f"mbrl_mujoco.commands.{module_name}":
                raise
            continue  # not built yet
        command = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(command)
        command.set_defaults(main=module.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.main(args)


if __name__ == "__main__":
    sys.exit(main())
