"""`mbrl-mujoco table`: the paper's Table 1 (and compute-time, diagnostics, sample-efficiency, robustness tables)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "print the results tables (paper's Table 1 layout) from a results store, opened read-only"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from mbrl_mujoco.viz.tables import FORMATS

    parser.add_argument("--results", default="runs/results.db", help="results store (default: runs/results.db)")
    parser.add_argument("--format", default="markdown", choices=FORMATS, help="output format (default: markdown)")
    parser.add_argument("--profile", default="all", help="only runs of this profile (default: all, one section each)")
    parser.add_argument("--backend", default="all", help="only runs of this backend (default: all, one section each)")
    parser.add_argument("--against-paper", action="store_true",
                        help="only our returns beside the paper's Table 1, and the models' ranks in both "
                             "(markdown or latex)")
    parser.add_argument("--out", default=None, metavar="FILE", help="write to FILE instead of standard output")


def main(args: argparse.Namespace) -> int:
    from mbrl_mujoco.results import ResultsStore, StoreError, summarize, superseded_configs
    from mbrl_mujoco.viz.tables import render

    profile = None if args.profile == "all" else args.profile
    backend = None if args.backend == "all" else args.backend
    try:
        with ResultsStore(args.results, readonly=True) as store:
            cells = summarize(store, profile=profile, backend=backend)
            if not cells:
                raise StoreError(no_finished_runs(store, profile, backend))
            several = superseded_configs(store, profile=profile, backend=backend)
        text = render(cells, args.format, against_paper=args.against_paper)
        if several:
            print("mbrl-mujoco table: note: cells with finished runs of several configurations (the latest run of "
                  f"each is shown): {', '.join(several)}", file=sys.stderr)
    except (StoreError, ValueError) as err:
        print(f"mbrl-mujoco table: error: {err}", file=sys.stderr)
        return 2
    if args.out:
        Path(args.out).write_text(text)
    else:
        sys.stdout.write(text)
    return 0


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
        counts = {s: sum(r.status == s for r in runs) for s in ("running", "failed")}
        message += f" ({counts['running']} running or interrupted, {counts['failed']} failed)"
    else:
        message += "; run `mbrl-mujoco bench` first"
    return message
