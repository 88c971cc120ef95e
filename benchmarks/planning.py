"""Milliseconds per control step of the planner for each model, beside the bare forward passes that step needs.

    python -m benchmarks.planning [--envs pendulum half_cheetah] [--models det_nn gp] [--seeds 1 5]
                                  [--gp-variants per_output:max_abs shared:mean_std]
                                  [--repeats 3] [--budget 60] [--threads N] [--device cpu|cuda]

A control step after the random episode is what the loop does at every step: random shooting (sample S × N × H
actions, `imagine`, score with the task's reward, top-k, copy the plan to the host) and the exploration draws
(coins and candidates; the model is asked only on the ~ε·S steps where some seed explores). The `bare` column is the
model's own cost for that step, measured in the same run on the same shapes: H calls of
`predict(S × N rows, variance=False)`; for the oracle, which has no predict, one `imagine` (its batched simulator
rollout). `overhead` = step / bare. `explore` is the extra cost of a step on which some seed explores (one
`predict(S × 50 rows, variance=True)`).

Settings are the paper profile's (N = 500, H = 20, Table 4 widths, E = 5, T = 20), the model fitted once (one
epoch: weights do not change the cost) on a full buffer of 2000 random transitions per seed. A configuration whose
first probe call predicts more than `--budget` seconds for its measurement is not timed; its row shows the
extrapolated step time, marked `~`. Times are medians; `cpu` is this process's CPU time per step (all threads),
which other processes on a shared machine disturb much less than wall time.

The GP is measured once per `--gp-variants` entry (`model.gp_kernel:model.gp_normalize`, set as overrides on the
profile; default: the profile's own setting), its rows labelled `gp[kernel:normalize]`.

Targets (issue 4): overhead ≤ 1.3× for det_nn on half_cheetah; S = 5 ≤ 2× S = 1 for det_nn on pendulum.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np
import torch
from mbrl_mujoco.tasks import Task, get_task

from benchmarks._common import (
    Timing,
    matmul_gflops,
    peak_memory_mib,
    print_table,
    timing,
)
from mbrl_mujoco.config import CHOICES, RunConfig
from mbrl_mujoco.loop import ReplayBuffer, build_model
from mbrl_mujoco.models import MODEL_NAMES
from mbrl_mujoco.models.base import DynamicsModel
from mbrl_mujoco.planning import Planner, planner_class
from mbrl_mujoco.planning.exploration import Explorer
from mbrl_mujoco.profiles import resolve_config, uses_setting
from mbrl_mujoco.seeding import SeedStreams, seed_streams, uniform
from mbrl_mujoco.sim import make_sim
from mbrl_mujoco.sim.base import BatchedSim


def random_buffer(task, sim, streams, size: int, device, dtype) -> tuple[ReplayBuffer, np.ndarray, np.ndarray]:
    """`size` random transitions per seed (episodes of the task's horizon), and the last observations and states."""
    buffer = ReplayBuffer(len(streams), size, task.obs_dim, task.act_dim, device=device, dtype=dtype)
    rng = np.random.default_rng(0)
    while len(buffer) < size:
        obs = sim.reset([s.reset for s in streams])
        rows = []
        for _ in range(min(task.horizon, size - len(buffer))):
            action = rng.uniform(task.act_low, task.act_high, (len(streams), task.act_dim))
            next_obs = sim.step(action)
            rows.append((obs, action, next_obs))
            obs = next_obs
        buffer.extend(*[torch.as_tensor(np.stack(x, axis=1), device=device, dtype=dtype) for x in zip(*rows)])
    return buffer, obs, sim.get_state()


GP_VARIANTS = [f"{k}:{n}" for k in CHOICES["model.gp_kernel"] for n in CHOICES["model.gp_normalize"]]
"""`kernel:normalize` pairs `--gp-variants` accepts."""


@dataclass
class Cell:
    """One cell ready to plan: its model fitted on a full random buffer, its planner, and the last observations
    `obs (S × obs_dim)` on the model's device. `sim` is still open; the caller closes it."""

    config: RunConfig
    task: Task
    streams: list[SeedStreams]
    sim: BatchedSim
    model: DynamicsModel
    planner: Planner
    obs: torch.Tensor


def fitted_cell(env: str, model_name: str, n_seeds: int, *, device: str, overrides: dict | None = None) -> Cell:
    """The paper profile's cell for `env` × `model_name` at S = `n_seeds`, the model fitted once (one epoch: weights
    do not change the cost) on a full buffer of random transitions, the simulator's state told to the model."""
    one_epoch = {"model.train.max_epochs": "1"} if uses_setting(model_name, "model.train.max_epochs") else {}
    config = resolve_config(env, model_name, profile="paper", seeds=range(n_seeds), device=device,
                            overrides={**one_epoch, **(overrides or {})})
    task = get_task(env, **config.task_options)
    streams = seed_streams(config.seeds, config.device)
    sim = make_sim(task, n_seeds, config.backend)
    model = build_model(config, task, [s.model for s in streams])
    buffer, obs, physics = random_buffer(task, sim, streams, config.buffer_size, config.device, config.torch_dtype)
    model.fit(*buffer.training_data())
    planner = planner_class(config.planner.name)(task, model, config.planner, [s.planner for s in streams])
    model.observe_state(physics)
    obs_t = torch.as_tensor(obs, device=config.device, dtype=config.torch_dtype)
    return Cell(config, task, list(streams), sim, model, planner, obs_t)


def measure(
    env: str, model_name: str, n_seeds: int, *, repeats: int, budget: float, device: str, gp_variant: str | None = None
) -> dict:
    overrides = {}
    if gp_variant is not None:
        kernel, normalize = gp_variant.split(":")
        overrides.update({"model.gp_kernel": kernel, "model.gp_normalize": normalize})
    cell = fitted_cell(env, model_name, n_seeds, device=device, overrides=overrides)
    config, task, streams, sim, model, planner, obs_t = (
        cell.config, cell.task, cell.streams, cell.sim, cell.model, cell.planner, cell.obs)
    explorer = Explorer(task, model, config.planner, [s.coin for s in streams], [s.candidates for s in streams])
    n, h = config.planner.n_sequences, config.planner.horizon

    nobody, everybody = np.zeros(n_seeds, dtype=bool), np.ones(n_seeds, dtype=bool)

    def step():
        with torch.no_grad():
            explorer.coin(1)
            plan = planner(obs_t, uncertainty=False)
            explorer(obs_t, nobody)
        return plan

    def explore():
        with torch.no_grad():
            return explorer(obs_t, everybody)

    actions = uniform([s.planner for s in streams], (n, h, task.act_dim), planner.low, planner.high)
    queries = torch.cat([obs_t[:, None].expand(-1, n, -1), actions[:, :, 0]], dim=-1)
    predicts = not model.predicts_from_state

    def bare():
        with torch.no_grad():
            if not predicts:
                return model.imagine(obs_t, actions)
            for _ in range(h):
                model.predict(queries, variance=False)

    # One probe call of the model's share, to decide whether a full measurement fits the budget.
    tic = time.perf_counter()
    with torch.no_grad():
        model.imagine(obs_t, actions) if not predicts else model.predict(queries, variance=False)
    probe = (time.perf_counter() - tic) * (1 if not predicts else h)
    row = {"env": env, "model": model_name, "S": n_seeds}
    if probe * 2 * (repeats + 1) > budget:
        row.update(step=Timing(probe, float("nan")), bare=None, explore=None, estimated=True)
    else:
        row.update(
            step=timing(step, repeats=repeats), bare=timing(bare, repeats=repeats),
            explore=timing(explore, repeats=repeats), estimated=False,
        )
    sim.close()
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", nargs="+", default=["pendulum", "half_cheetah"])
    parser.add_argument("--models", nargs="+", default=list(MODEL_NAMES), choices=MODEL_NAMES)
    parser.add_argument("--seeds", nargs="+", type=int, default=[1, 5], help="seed counts S to measure")
    parser.add_argument("--gp-variants", nargs="+", choices=GP_VARIANTS, metavar="KERNEL:NORMALIZE",
                        help=f"GP settings to measure, of {', '.join(GP_VARIANTS)} (default: the profile's)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--budget", type=float, default=60.0, help="seconds one configuration may take to measure")
    parser.add_argument("--threads", type=int, help="torch threads (default: torch's choice)")
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    gflops = matmul_gflops(device=args.device)
    rows, results = [], {}
    runs = [
        (model, variant, model if variant is None else f"{model}[{variant}]")
        for model in args.models
        for variant in ((args.gp_variants or [None]) if model == "gp" else [None])
    ]
    for env in args.envs:
        for model_name, variant, model in runs:
            for s in args.seeds:
                try:
                    r = measure(env, model_name, s, repeats=args.repeats, budget=args.budget, device=args.device,
                                gp_variant=variant)
                except Exception as err:  # one broken model must not cost the rest of the table
                    print(f"  {env}/{model} S={s} failed: {type(err).__name__}: {err}", flush=True)
                    rows.append([env, model, s, "failed", *["–"] * 6])
                    continue
                results[env, model, s] = r
                mark = "~" if r["estimated"] else ""
                bare = r["bare"]
                one = results.get((env, model, args.seeds[0]))
                lockstep = (
                    f"{r['step'].cpu / one['step'].cpu:.2f}x"
                    if one is not None and s != args.seeds[0] and not r["estimated"] and not one["estimated"]
                    else "–"
                )
                rows.append([
                    env, model, s,
                    f"{mark}{1e3 * r['step'].wall:.1f}",
                    "–" if r["estimated"] else f"{1e3 * r['step'].cpu:.1f}",
                    "–" if bare is None else f"{1e3 * bare.wall:.1f}",
                    "–" if bare is None else f"{1e3 * bare.cpu:.1f}",
                    "–" if bare is None else f"{r['step'].cpu / bare.cpu:.2f}x",
                    lockstep,
                    "–" if r["explore"] is None else f"{1e3 * r['explore'].cpu:.1f}",
                ])
                print(f"  measured {env}/{model} S={s}: {mark}{1e3 * r['step'].wall:.1f} ms", flush=True)
    print()
    print_table(
        ["env", "model", "S", "step ms", "step cpu ms", "bare ms", "bare cpu ms", "overhead (cpu)",
         f"vs S={args.seeds[0]} (cpu)", "explore cpu ms"],
        rows,
        title=(
            f"planning step, paper sizes (N=500, H=20), device {args.device}, torch threads {torch.get_num_threads()}; "
            f"dense matmul {gflops:.0f} GFLOP/s; peak memory {peak_memory_mib():.0f} MiB"
        ),
    )


if __name__ == "__main__":
    main()
