"""The command line: `mbrl-mujoco SUBCOMMAND ...`, one module per subcommand in mbrl_mujoco.commands."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading

from mbrl_mujoco.commands import bench, crosscheck, models, plot, reproduce, run, table, tasks, trust

COMMANDS = {"tasks": tasks, "models": models, "run": run, "bench": bench, "table": table, "plot": plot,
            "crosscheck": crosscheck, "reproduce": reproduce, "trust": trust}
"""Subcommand -> its module, which has HELP, add_arguments(parser) and main(args) -> int."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mbrl-mujoco",
        description="Which dynamics model should I trust? The 'Which Model to Trust' MBRL benchmark on MuJoCo.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module in COMMANDS.items():
        command = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(command)
        command.set_defaults(main=module.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # SIGTERM (`kill`, a batch scheduler's time limit) stops a command as Ctrl-C does: a bench marks its runs in
    # flight interrupted, keeps their checkpoints and closes the store cleanly. (A process started in the
    # background by a script ignores SIGINT, so SIGTERM is the signal that reaches it.)
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _interrupt) if in_main_thread else None
    try:
        return args.main(args)
    except BrokenPipeError:  # the reader went away (`mbrl-mujoco models | head`): stop quietly, as `cat` does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so that the final flush at exit is quiet
        return 128 + 13  # the shell's status for SIGPIPE
    finally:
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


if __name__ == "__main__":
    sys.exit(main())
