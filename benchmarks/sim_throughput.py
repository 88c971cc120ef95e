"""Simulated control steps per second at each layer, per task, so that the overhead of each layer is visible.

    python -m benchmarks.sim_throughput [--tasks pendulum hopper] [--repeats 5] [--nthread 2]

Columns (all in control steps per second; one control step = frame_skip physics steps):
- `mj_step`: a bare Python loop of `mujoco.mj_step` on one MjData, the floor under everything else;
- `gym`: `gymnasium.make(task.gym_id)`, one environment, `env.step` (observation, reward terms, wrappers);
- `step S=5`, `step S=500`: our `MujocoSim.step` on S copies (validation, clipping, S mj_step loops, observations);
- `rollout`: `MujocoSim.rollout` of 500 sequences × 20 control steps (mujoco's threaded native rollout);
- `batch S=500`, `rollout-step S=500`: two alternatives for `step()` at large S, measured to decide whether
  step() should use them: `mujoco.batch.Batch.step` (state rows with warm start, one call) and one
  `rollout` call of nstep = frame_skip (which does not return the warm start, so it cannot continue exactly).
Each figure is the median of `--repeats` timings, printed twice: per wall-clock second, and per CPU-second of this
process (threads summed), which other processes on a shared machine disturb much less. The dense matmul rate
(float32, torch) is printed beside.
"""

from __future__ import annotations

import argparse
import warnings

import mujoco
import numpy as np
import torch

from benchmarks._common import Timing, matmul_gflops, peak_memory_mib, print_table, timing
from mbrl_mujoco.sim.mujoco_sim import MujocoSim, default_threads
from mbrl_mujoco.tasks import TASK_NAMES, get_task


Measurement = tuple[int, Timing]
"""Control steps simulated per timed call, and the call's median timing."""


def raw_mj_step(task, n_steps: int, repeats: int) -> Measurement | str:
    model, data = task.model, mujoco.MjData(task.model)
    actions = np.random.default_rng(0).uniform(task.act_low, task.act_high, (n_steps, task.act_dim))

    def run():
        mujoco.mj_resetData(model, data)
        for action in actions:
            data.ctrl[:] = action
            for _ in range(task.frame_skip):
                mujoco.mj_step(model, data)

    return n_steps, timing(run, repeats=repeats)


def gym_env(task, n_steps: int, repeats: int) -> Measurement | str:
    try:
        import gymnasium

        import mbrl_mujoco  # noqa: F401  registers the ids

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = gymnasium.make(task.gym_id)
    except Exception as error:  # the gym layer is someone else's module; report, do not fail the benchmark
        return f"n/a ({type(error).__name__})"
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(task.act_low, task.act_high, (n_steps, task.act_dim))

    def run():
        env.reset(seed=0)
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()

    result = n_steps, timing(run, repeats=repeats)
    env.close()
    return result


def sim_step(task, n_copies: int, n_calls: int, repeats: int) -> Measurement | str:
    sim = MujocoSim(task, n_copies)
    sim.reset([np.random.default_rng(k) for k in range(n_copies)])
    actions = np.random.default_rng(0).uniform(task.act_low, task.act_high, (n_calls, n_copies, task.act_dim))
    start = sim.get_state()

    def run():
        sim.set_state(start)
        for action in actions:
            sim.step(action)

    return n_copies * n_calls, timing(run, repeats=repeats)


def sim_rollout(task, batch: int, horizon: int, repeats: int, nthread: int) -> Measurement | str:
    sim = MujocoSim(task, batch, nthread=nthread)
    sim.reset([np.random.default_rng(k) for k in range(batch)])
    states = sim.get_state()
    actions = np.random.default_rng(0).uniform(task.act_low, task.act_high, (batch, horizon, task.act_dim))
    return batch * horizon, timing(lambda: sim.rollout(states, actions), repeats=repeats)


def batch_step(task, n_copies: int, n_calls: int, repeats: int, nthread: int) -> Measurement | str:
    from mujoco import batch as mj_batch

    sims = mj_batch.Batch(task.model, nsim=n_copies, nthread=nthread)
    ctrl, qpos, qvel, sensordata = sims.bind("ctrl"), sims.bind("qpos"), sims.bind("qvel"), sims.bind("sensordata")
    actions = np.random.default_rng(0).uniform(task.act_low, task.act_high, (n_calls, n_copies, task.act_dim))

    def run():
        sims.reset()
        for action in actions:
            ctrl[:] = action
            sims.step(nstep=task.frame_skip)
            task.observation(qpos, qvel, sensordata)  # what step() would return

    return n_copies * n_calls, timing(run, repeats=repeats)


def rollout_step(task, n_copies: int, n_calls: int, repeats: int, nthread: int) -> Measurement | str:
    from mujoco import rollout as mj_rollout

    pool = mj_rollout.Rollout(nthread=nthread)
    datas = [mujoco.MjData(task.model) for _ in range(nthread)]
    sim = MujocoSim(task, n_copies)
    sim.reset([np.random.default_rng(k) for k in range(n_copies)])
    start = np.ascontiguousarray(sim.get_state()[:, sim.layout.physics])
    actions = np.random.default_rng(0).uniform(task.act_low, task.act_high, (n_calls, n_copies, 1, task.act_dim))
    fs = task.frame_skip

    def run():
        state = start
        for action in actions:
            out_state, out_sensor = pool.rollout(task.model, datas, state, np.repeat(action, fs, axis=1), nstep=fs)
            state = np.ascontiguousarray(out_state[:, -1])
            task.observation(state[:, sim.layout.qpos], state[:, sim.layout.qvel], out_sensor[:, -1])

    result = n_copies * n_calls, timing(run, repeats=repeats)
    pool.close()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", nargs="*", default=list(TASK_NAMES), choices=TASK_NAMES)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--nthread", type=int, default=default_threads(), help="rollout / batch threads")
    args = parser.parse_args()

    header = ["task", "mj_step", "gym", "step S=5", "step S=500", "rollout 500×20", "batch S=500", "rollout-step S=500"]
    wall_rows, cpu_rows = [], []
    for name in args.tasks:
        try:
            task = get_task(name)
        except ImportError as error:
            wall_rows.append([name, f"n/a ({error.name})"] + [""] * (len(header) - 2))
            cpu_rows.append(wall_rows[-1])
            continue
        r = args.repeats
        measured = [
            raw_mj_step(task, 1000, r),
            gym_env(task, 1000, r),
            sim_step(task, 5, 200, r),
            sim_step(task, 500, 4, r),
            sim_rollout(task, 500, 20, r, args.nthread),
            batch_step(task, 500, 4, r, args.nthread),
            rollout_step(task, 500, 4, r, args.nthread),
        ]
        wall_rows.append([name] + [m if isinstance(m, str) else f"{m[0] / m[1].wall:,.0f}" for m in measured])
        cpu_rows.append([name] + [m if isinstance(m, str) else f"{m[0] / m[1].cpu:,.0f}" for m in measured])
    setting = (
        f"median of {args.repeats}; rollout/batch threads: {args.nthread}; torch threads: {torch.get_num_threads()}; "
        f"dense matmul: {matmul_gflops():.0f} GFLOP/s (float32)"
    )
    print_table(header, wall_rows, title=f"Control steps per second, wall clock ({setting})")
    print()
    print_table(header, cpu_rows, title="Control steps per CPU-second (all threads summed; robust to a shared machine)")
    print(f"\npeak memory {peak_memory_mib():.0f} MiB")


if __name__ == "__main__":
    main()
