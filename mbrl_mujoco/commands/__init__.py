"""One module per `mbrl-mujoco` subcommand, each with HELP, add_arguments(parser) and main(args) -> exit code."""

from __future__ import annotations

import argparse
import unicodedata

DEFAULT_RESULTS = "runs/results.db"
"""Where every command reads and writes the results store unless told otherwise (`--results`)."""


def positive_int(text: str) -> int:
    """argparse type: an integer ≥ 1, with a message naming what was given."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def seed_list(text: str) -> tuple[int, ...]:
    """argparse type: distinct non-negative integers separated by commas, e.g. '0,1,2'."""
    try:
        seeds = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated non-negative integers, e.g. 0,1,2, got {text!r}") from None
    if not seeds or any(s < 0 for s in seeds):
        raise argparse.ArgumentTypeError(f"expected comma-separated non-negative integers, e.g. 0,1,2, got {text!r}")
    if len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"seeds must be distinct, got {text!r}")
    return seeds


def markdown_table(header: list[str], rows: list[list[str]]) -> list[str]:
    """The lines of an aligned markdown table. Widths count printed columns: combining marks (the dot of θ̇)
    take none."""
    def width(text: str) -> int:
        return sum(not unicodedata.combining(ch) for ch in text)

    lines = [header, *rows]
    widths = [max(width(line[i]) for line in lines) for i in range(len(header))]
    out = ["| " + " | ".join(c + " " * (w - width(c)) for c, w in zip(line, widths)) + " |" for line in lines]
    out.insert(1, "| " + " | ".join("-" * w for w in widths) + " |")
    return out


VARIANT_HELP = ("a named bundle of settings, applied before --set: 'ours', every choice the authors' code made "
                "where the paper is silent back to our earlier reading (the results stored before they became the "
                "defaults); a variant is a table row of its own")

PLANNER_HELP = ("the planner: random_shooting (the paper's, default), cem (PETS's cross-entropy method at the same "
                "model calls per step), an installed plugin's name or module:Class; the same as --set planner.name=NAME")


def with_planner(overrides: dict[str, str], planner: str | None) -> dict[str, str]:
    """The `--set` overrides with `--planner`'s choice among them (it wins over a --set planner.name)."""
    return overrides if planner is None else {**overrides, "planner.name": planner}
