"""A quick `run` on a machine that another process keeps busy: the threading defaults against torch's own.

Starts `--competitors` busy-looping processes (default 1), then times the same `mbrl-mujoco run` command in
alternating rounds under three settings:

- `torch default`: what `run` did before, torch's thread count (one per core), OpenMP's own wait policy (its
  threads spin a while before they sleep);
- `passive`: the same with `OMP_WAIT_POLICY=PASSIVE` (waiting threads sleep at once);
- `defaults now`: `run` as it is, threads = the cores not busy now (`grid.free_cores`);
- `--threads 1`, for reference.

Medians of `--repeats` rounds; ratios against `torch default` from the same rounds. Run it on an otherwise idle
machine (pause other work), with `--competitors 0` for the idle figure:

    python -m benchmarks.busy_machine --repeats 5
    python -m benchmarks.busy_machine --repeats 5 --competitors 0
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import statistics
import subprocess
import sys
import time

from benchmarks._common import matmul_gflops, print_table

SETTINGS = {
    "torch default": ({}, ["--threads", str(os.cpu_count() or 1)]),
    "passive": ({"OMP_WAIT_POLICY": "PASSIVE"}, ["--threads", str(os.cpu_count() or 1)]),
    "defaults now": ({}, []),
    "--threads 1": ({}, ["--threads", "1"]),
}


def busy() -> None:
    while True:
        pass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pendulum")
    parser.add_argument("--model", default="det_ensemble")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--competitors", type=int, default=1)
    args = parser.parse_args()
    rate = matmul_gflops()
    command = [sys.executable, "-m", "mbrl_mujoco", "run", "--env", args.env, "--model", args.model,
               "--profile", "quick", "--no-store", "--no-progress"]
    competitors = [mp.get_context("spawn").Process(target=busy, daemon=True) for _ in range(args.competitors)]
    for process in competitors:
        process.start()
    time.sleep(3)  # let the load average see them (it is what the defaults read)
    seconds: dict[str, list[float]] = {name: [] for name in SETTINGS}
    try:
        for _ in range(args.repeats):
            for name, (env, extra) in SETTINGS.items():
                tic = time.perf_counter()
                subprocess.run(command + extra, env={**os.environ, **env}, check=True, capture_output=True)
                seconds[name].append(time.perf_counter() - tic)
    finally:
        for process in competitors:
            process.terminate()
    base = statistics.median(seconds["torch default"])
    rows = [[name, f"{statistics.median(s):.1f}", f"{min(s):.1f}–{max(s):.1f}", f"{statistics.median(s) / base:.2f}"]
            for name, s in seconds.items()]
    print_table(["setting", "median s", "range", "× torch default"], rows,
                title=f"quick `run` of {args.env}/{args.model} beside {args.competitors} busy process(es) on "
                      f"{os.cpu_count()} cores; medians of {args.repeats}; matmul {rate:.0f} GFLOP/s")


if __name__ == "__main__":
    main()
