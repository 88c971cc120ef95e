"""How near `profiles.cost_estimate` comes to the time the committed cells took, and its rates refitted to them.

    python -m benchmarks.cost_estimate [--stores results/*/results.db]

For every finished run in the stores: (time_planning + time_training) / cost_estimate(config), summarised per
model (min, median, max). Then the rates themselves fitted again: `cost_estimate` is linear in its constants, so
each constant's share of a cell is the estimate with that constant at 1 and the others at 0. The planning
constants are fitted to `time_planning` and the training ones to `time_training`, each by non-negative least
squares in relative error, the cells of every store alike. Paste the fitted values into `profiles.py` after a
campaign has added cells of a kind the stores did not hold (a wider network, another mask scheme).

The times are wall-clock on the machine that ran each cell, so the fit is that machine's (the development machine
for the committed stores); the matmul rate printed beside it says how fast this one is.
"""

from __future__ import annotations

import argparse
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from scipy.optimize import nnls

from benchmarks._common import matmul_gflops, print_table
from mbrl_mujoco import profiles
from mbrl_mujoco.config import config_from_dict
from mbrl_mujoco.results import ResultsStore

PLANNING = ("FLOP_S", "UNIT_S", "MODEL_CALL_S", "MASK_S", "GP_ENTRY_S", "SIM_STEP_S", "BULLET_STEP_S")
TRAINING = ("TRAIN_FLOP_S", "BATCH_S")
"""`profiles`' rates, by the part of a cell's time each costs."""


@contextmanager
def rates(**values: float):
    """`profiles`' rates set to `values` (the others to 0) inside the block."""
    saved = {name: getattr(profiles, name) for name in PLANNING + TRAINING}
    try:
        for name in saved:
            setattr(profiles, name, values.get(name, 0.0))
        yield
    finally:
        for name, value in saved.items():
            setattr(profiles, name, value)


def shares(config, names: tuple[str, ...]) -> np.ndarray:
    """The estimate of `config` per unit of each rate in `names`."""
    out = []
    for name in names:
        with rates(**{name: 1.0}):
            out.append(profiles.cost_estimate(config))
    return np.array(out)


def fit(features: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Non-negative rates minimising the relative error of `features @ rates` against `times` (cells with no time
    in this part, or no feature, left out)."""
    used = (times > 0) & (features.sum(axis=1) > 0)
    solution, _ = nnls(features[used] / times[used, None], np.ones(used.sum()))
    return solution


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stores", nargs="+", type=Path, default=sorted(Path("results").glob("*/results.db")))
    args = parser.parse_args()
    runs = []
    for path in args.stores:
        with ResultsStore(path, readonly=True) as store:
            runs += [(config_from_dict(run.config), run.time_planning, run.time_training)
                     for run in store.runs(status="done")]
    if not runs:
        raise SystemExit(f"no finished runs in {', '.join(map(str, args.stores))}")
    configs, planning, training = zip(*runs)
    planning, training = np.array(planning), np.array(training)
    ratios = (planning + training) / np.array([profiles.cost_estimate(c) for c in configs])
    rows = []
    for model in sorted({c.model.name for c in configs}):
        r = ratios[[c.model.name == model for c in configs]]
        rows.append([model, len(r), f"{r.min():.2f}", f"{np.median(r):.2f}", f"{r.max():.2f}"])
    rows.append(["all", len(ratios), f"{ratios.min():.2f}", f"{np.median(ratios):.2f}", f"{ratios.max():.2f}"])
    print_table(["model", "cells", "min", "median", "max"], rows,
                title=f"time taken / estimate, {len(args.stores)} stores ({matmul_gflops():.0f} GFLOP/s matmul here)")
    fitted = {}
    for names, times in ((PLANNING, planning), (TRAINING, training)):
        fitted.update(zip(names, fit(np.array([shares(c, names) for c in configs]), times)))
    with rates(**fitted):
        refit = (planning + training) / np.array([profiles.cost_estimate(c) for c in configs])
    print_table(["rate", "now", "fitted"],
                [[name, f"{getattr(profiles, name):.3g}", f"{fitted[name]:.3g}"] for name in PLANNING + TRAINING],
                title=f"the rates refitted: time taken / estimate {refit.min():.2f}–{refit.max():.2f}, "
                      f"median {np.median(refit):.2f}")


if __name__ == "__main__":
    main()
