"""The paper walkers on each engine, side by side: the pybullet backend (pybullet-gym's own world, checked step by
step against recordings of pybullet-gym in tests/test_pybullet_gym_world.py) against MuJoCo's two contact laws.

    python -m benchmarks.walkers_world [--tasks hopper half_cheetah] [--episodes 200] [--oracle-seeds 3]

Per task and engine, from the same resets (seeds 0 … N−1 of the task's reset draw) and the same uniform random
actions:
- `launched`: the fraction of resets whose root rises faster than 1 m/s within the first 3 steps (a foot that
  starts inside the floor, thrown out by the contacts), and of those the median and largest speed and the median
  and largest height the root reaches in the first 60 steps;
- `random return`: the paper's return of the 500-step random episodes: mean ± s.d., median and minimum;
- `error 1 / 10 / 50`: the median over resets of the largest observation error against the pybullet backend after
  1, 10 and 50 steps (contacts are chaotic: pybullet-gym against itself parts after 1-61 steps);
- `oracle`: the planned return of the oracle (random shooting through the engine's own dynamics) at the quick
  profile's sizes (N = 40, H = 10, 150 steps), its second episode, mean over `--oracle-seeds` seeds: what the
  oracle's row is on each engine. 0 seeds skips it.
The dense matmul rate is printed beside (the usual header), though nothing here is a timing.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
import torch

from benchmarks._common import matmul_gflops, print_table
from mbrl_mujoco.sim import make_sim
from mbrl_mujoco.tasks import get_task

ENGINES = {  # label -> (backend, task options)
    "pybullet (pybullet-gym's world)": ("pybullet", {}),
    "mujoco, erp contacts (default)": ("mujoco", {}),
    "mujoco, stiff contacts": ("mujoco", {"contacts": "stiff"}),
}
LAUNCH_SPEED = 1.0


def episodes(name: str, backend: str, options: dict, n: int, steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Observations `(n × steps+1 × obs)`, actions `(n × steps × act)` and root height and vertical speed
    `(n × steps+1 × 2)` of n random episodes from resets 0 … n−1, all copies stepped together."""
    task = get_task(name, variant="paper", **options)
    actions = np.random.default_rng(12345).uniform(-1, 1, (n, steps, task.act_dim))
    z, vz = task.model.joint("rootz").qposadr[0], task.model.joint("rootz").dofadr[0]
    with make_sim(task, n, backend) as sim:
        obs = [sim.reset([np.random.default_rng(seed) for seed in range(n)], episode=1)]
        root = [_root(sim, z, vz)]
        for t in range(steps):
            obs.append(sim.step(actions[:, t]))
            root.append(_root(sim, z, vz))
    return np.stack(obs, 1), actions, np.stack(root, 1)


def _root(sim, z: int, vz: int) -> np.ndarray:
    """Root height and vertical speed `(S × 2)` of every copy."""
    state = sim.get_state()
    return np.stack([state[:, sim.layout.qpos][:, z], state[:, sim.layout.qvel][:, vz]], 1)


def returns(name: str, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
    task = get_task(name, variant="paper")
    rewards = task.reward(torch.as_tensor(obs[:, 1:]), torch.as_tensor(actions))
    return rewards.sum(-1).numpy()


def oracle_return(name: str, backend: str, options: dict, seeds: int) -> float:
    from mbrl_mujoco.loop import run_cell
    from mbrl_mujoco.profiles import resolve_config

    config = resolve_config(name, "oracle", profile="quick", seeds=tuple(range(seeds)), device="cpu", backend=backend)
    config = replace(config, episodes=2, task_options={**config.task_options, **options})
    return float(run_cell(config).returns[1].mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["hopper", "half_cheetah"])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--oracle-seeds", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"dense matmul: {matmul_gflops():.0f} GFLOP/s (float32, torch); {args.episodes} random episodes of {args.steps} steps per engine")
    for name in args.tasks:
        runs = {label: episodes(name, backend, options, args.episodes, args.steps) for label, (backend, options) in ENGINES.items()}
        reference = runs[next(iter(ENGINES))][0]
        rows = []
        for label, (obs, actions, root) in runs.items():
            speed = root[:, 1:4, 1].max(1)
            launched = speed > LAUNCH_SPEED
            height = root[:, :61, 0].max(1) - root[:, 0, 0]
            ret = returns(name, obs, actions)
            error = np.abs(obs - reference).max(-1)
            backend, options = ENGINES[label]
            oracle = f"{oracle_return(name, backend, options, args.oracle_seeds):.1f}" if args.oracle_seeds else "-"
            rows.append([
                label, f"{launched.mean():.0%}",
                f"{np.median(speed[launched]):.1f} / {speed.max():.1f}" if launched.any() else "-",
                f"{np.median(height[launched]):.2f} / {height.max():.2f}" if launched.any() else "-",
                f"{ret.mean():.1f} ± {ret.std(ddof=1):.1f}", f"{np.median(ret):.1f}", f"{ret.min():.1f}",
                " / ".join(f"{np.median(error[:, k]):.2g}" for k in (1, 10, 50)), oracle,
            ])
        print_table(
            ["engine", "launched", "launch m/s (median / max)", "height m (median / max)", "random return",
             "median", "min", "error 1 / 10 / 50", "oracle"],
            rows, title=f"{name} (paper variant)",
        )


if __name__ == "__main__":
    main()
