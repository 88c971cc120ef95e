"""`mbrl-mujoco plot`: learning curves (the paper's Figure 1), compute time, the aggregate and the ablations' figures
from a results store."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mbrl_mujoco.commands import DEFAULT_RESULTS

HELP = ("plot the paper's Figure 1 (a panel per task, at a two-column and a one-column width), learning curves per "
        "task, compute time, the aggregate over tasks and the ablations beside their faithful rows from a results "
        "store")

FORMATS = ("png", "pdf", "svg")
"""`--format`: PDF and SVG are vector figures with their text embedded (`mbrl_mujoco.viz.plots.VECTOR_RC`); kept here
and checked against `plots.FIGURE_FORMATS` by the tests, so that `plot --help` imports no matplotlib."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--results", default=DEFAULT_RESULTS, help=f"results store (default: {DEFAULT_RESULTS})")
    parser.add_argument("--env", default=None, help="only this task (default: every task in the store)")
    parser.add_argument("--out", required=True, metavar="DIR", help="folder for the figures (created if missing)")
    parser.add_argument("--profile", default="all", help="only runs of this profile (default: all)")
    parser.add_argument("--backend", default="all",
                        help="only runs of this backend, or 'faithful': each task's runs on the engine of the "
                             "environment it rebuilds, the paper's walkers on pybullet and the rest on mujoco "
                             "(default: all)")
    parser.add_argument("--format", default="png", metavar="FORMATS",
                        help=f"comma-separated figure formats, each figure written in each: {', '.join(FORMATS)} "
                             "(default: png). pdf and svg are vector figures with their fonts embedded, for a paper "
                             "(this option replaced --formats)")
    parser.add_argument("--rows", default="faithful", metavar="ROWS",
                        help="the rows of Figure 1, the curves, compute time and the aggregate: 'faithful' (default), "
                             "the profile's own configuration of each model (variant ''), so the paper's models and "
                             "the oracle; 'all', every variant and ablation too; or comma-separated rows as MODEL for "
                             "a model's faithful row and MODEL:VARIANT for a variant (e.g. det_nn,gp,det_nn:ours), or "
                             "a row's label as `table` prints it. The aggregate's matrix holds the models' own rows "
                             "among them; the ablation figures draw every variant beside its faithful row, or for a "
                             "list the variants it names")


def main(args: argparse.Namespace) -> int:
    from mbrl_mujoco.commands.bench import parse_names
    from mbrl_mujoco.commands.table import no_finished_runs
    from mbrl_mujoco.results import ResultsStore, StoreError, write_error
    from mbrl_mujoco.statistics import summarize
    from mbrl_mujoco.tasks import TASK_NAMES
    from mbrl_mujoco.viz.plots import figure1_caption, write_figures
    from mbrl_mujoco.viz.tables import ROW_SELECTIONS, group_cells, select_rows

    profile = None if args.profile == "all" else args.profile
    backend = None if args.backend == "all" else args.backend
    try:
        formats = parse_names(args.format, FORMATS, "figure format")
        if args.env is not None and args.env not in TASK_NAMES:
            raise ValueError(f"unknown task {args.env!r}; valid tasks: {', '.join(TASK_NAMES)}")
        with ResultsStore(args.results, readonly=True) as store:
            cells = [c for c in summarize(store, profile=profile, backend=backend) if args.env in (None, c.env)]
            if not cells:
                raise StoreError(no_finished_runs(store, profile, backend)
                                 + (f" (looked for task {args.env})" if args.env else ""))
        rows = select_rows(args.rows, list(dict.fromkeys(c.row for c in cells)))
        # the ablation figures: every variant for a named selection, else the variants listed
        variants = None if args.rows.strip() in ROW_SELECTIONS else [r for r in rows if r[1]]
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise ValueError(f"--out {out} is a file; give a folder for the figures")
        out.mkdir(parents=True, exist_ok=True)
        if (why := write_error(out)) is not None:
            raise StoreError(f"cannot write figures: folder {out} is not writable ({why})")
    except (ValueError, StoreError) as err:
        print(f"mbrl-mujoco plot: error: {err}", file=sys.stderr)
        return 2
    groups = group_cells(cells)
    written = []
    for (group_profile, group_backend), every in groups.items():
        group = [c for c in every if c.row in rows]
        if not group:  # none of the rows asked for ran in this group
            continue
        prefix = f"{group_profile}_{group_backend}_" if len(groups) > 1 else ""
        written += write_figures(every, out, rows=rows, variants=variants, formats=formats, prefix=prefix)
        envs = list(dict.fromkeys(c.env for c in group))
        shows_oracle = any(c.model == "oracle" for c in group)
        oracle = "; the oracle (dashed) plans with the simulator itself" if shows_oracle else ""
        print(f"{prefix}figure1 caption: a panel per task, the return per episode: {figure1_caption(group, envs)}"
              + oracle)
    for path in written:
        print(path)
    return 0
