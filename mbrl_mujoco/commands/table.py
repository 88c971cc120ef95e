"""`mbrl-mujoco table`: the paper's Table 1 (and compute-time, diagnostics, sample-efficiency, robustness tables)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mbrl_mujoco.commands import DEFAULT_RESULTS

HELP = ("print the results tables from a results store, opened read-only: the paper's Table 1 layout first, then "
        "seed statistics, sample efficiency, robustness, compute, diagnostics and the aggregate over tasks")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from mbrl_mujoco.viz.tables import FORMATS, SECTIONS

    parser.add_argument("--results", default=DEFAULT_RESULTS, help=f"results store (default: {DEFAULT_RESULTS})")
    parser.add_argument("--format", default="markdown", choices=FORMATS, help="output format (default: markdown)")
    parser.add_argument("--section", default=None, choices=SECTIONS, metavar="NAME",
                        help="print only this part, in any format (default: all of them, the paper's Table 1 layout "
                             "first): " + "; ".join(f"{name}: {what}" for name, what in SECTIONS.items())
                             .replace("%", "%%"))  # argparse formats help with %
    parser.add_argument("--profile", default="all", help="only runs of this profile (default: all, one section each)")
    parser.add_argument("--backend", default="all",
                        help="only runs of this backend, or 'faithful': each task's runs on the engine of the "
                             "environment it rebuilds, the paper's walkers on pybullet and the rest on mujoco "
                             "(default: all, one section each)")
    parser.add_argument("--against-paper", action="store_true",
                        help="only our returns beside the paper's Table 1, and the models' ranks in both "
                             "(markdown or latex)")
    parser.add_argument("--out", default=None, metavar="FILE", help="write to FILE instead of standard output")


def main(args: argparse.Namespace) -> int:
    from mbrl_mujoco.results import ResultsStore, StoreError
    from mbrl_mujoco.statistics import summarize
    from mbrl_mujoco.viz.tables import render

    profile = None if args.profile == "all" else args.profile
    backend = None if args.backend == "all" else args.backend
    try:
        out = check_out(args.out) if args.out else None
        with ResultsStore(args.results, readonly=True) as store:
            cells = summarize(store, profile=profile, backend=backend)
            if not cells:
                raise StoreError(no_finished_runs(store, profile, backend))
        text = render(cells, args.format, against_paper=args.against_paper, section=args.section)
    except (StoreError, ValueError) as err:
        print(f"mbrl-mujoco table: error: {err}", file=sys.stderr)
        return 2
    if out is None:
        sys.stdout.write(text)
        return 0
    try:
        out.write_text(text)
    except OSError as err:
        print(f"mbrl-mujoco table: error: cannot write {out}: {err.strerror}", file=sys.stderr)
        return 2
    return 0


def check_out(path: str) -> Path:
    """The `--out` file, refused before any work if its folder is missing or if it is a results store (or any
    SQLite file), which writing the table would destroy."""
    from mbrl_mujoco.results import is_sqlite_file

    out = Path(path)
    if not out.parent.is_dir():
        raise ValueError(f"--out {path}: folder {out.parent} does not exist")
    if out.is_dir():
        raise ValueError(f"--out {path} is a folder; give a file name")
    try:
        sqlite = out.is_file() and is_sqlite_file(out)
    except OSError as err:
        raise ValueError(f"--out {path} cannot be read: {err.strerror}") from None
    if sqlite:
        raise ValueError(f"--out {path} is an SQLite file (a results store?); refusing to overwrite it with the table")
    return out


def no_finished_runs(store, profile: str | None, backend: str | None) -> str:
    """Why there is nothing to show, with what the store does hold."""
    runs = store.runs()
    where = ", ".join(f"{k} {v}" for k, v in (("profile", profile), ("backend", backend)) if v)
    message = f"no finished runs in {store.path}" + (f" for {where}" if where else "")
    done = [r for r in runs if r.status == "done"]
    if done:
        groups = sorted({(r.profile, r.backend) for r in done})
        message += "; finished runs exist for " + ", ".join(f"profile {p}, backend {b}" for p, b in groups)
    elif runs:
        counts = {s: sum(r.status == s for r in runs) for s in ("running", "interrupted", "failed")}
        message += " (" + ", ".join(f"{n} {s}" for s, n in counts.items() if n) + ")"
    else:
        message += "; run `mbrl-mujoco bench` first"
    return message
