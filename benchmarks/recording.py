"""What a rerun recording costs: a quick run with and without `--record`, and the recorder alone on every task.

    python -m benchmarks.recording [--task pendulum] [--model oracle] [--episodes 2] [--repeats 3] [--skip-loop]

Table 1, a real run (`run_cell`, quick profile, 5 seeds) in four variants, interleaved within each repeat so that
the shared machine's load falls on all alike; medians over `--repeats`:
- `plain`: no observer;
- `steps only`: an observer that wants steps and does nothing: the loop's own cost of building StepEvents (the
  plan's epistemic variance and runners-up, rewards, states), paid by any step observer;
- `record last`: the recorder with the default `--record-episodes last`;
- `record all`: every episode recorded, which also gives the file size per 1000 recorded steps.
`cpu s` is this process's CPU time, which other processes on a shared machine disturb less than the wall clock;
`recorder s` is the time spent inside the recorder's own methods, and `of plain wall` its share of a plain run.
`MiB / 1000 steps` divides the file by the recorded steps (planned and random ones alike; the random first episode
has no plans, so it is smaller). The default model is the oracle because it
plans fastest, so the recorder's share is largest there: a bound for the learnt models. The one-time cost of
rerun's first recording in a process (pyarrow loading pandas on first use, about a second) is measured apart.

Table 2, the recorder alone on synthetic events of realistic size for each task (states from real MuJoCo steps
under random actions; plans of H = 20 with 3 runners-up and an epistemic band, the paper's sizes): milliseconds per
recorded step and MiB per 1000 steps.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from benchmarks._common import matmul_gflops, peak_memory_mib, print_table
from mbrl_mujoco.events import BaseObserver, EpisodeEvent, Plan, StepEvent
from mbrl_mujoco.tasks import TASK_NAMES, get_task
from mbrl_mujoco.viz.recording import RerunRecorder

MiB = 2**20


class StepsOnly(BaseObserver):
    """Wants steps, does nothing: isolates the loop's cost of reporting them."""

    wants_steps = True


class Timed(BaseObserver):
    """Forwards to `inner`, adding up the seconds spent inside it."""

    def __init__(self, inner: BaseObserver):
        self.inner, self.seconds = inner, 0.0
        self.wants_steps = inner.wants_steps

    def _timed(self, method, *args):
        tic = time.perf_counter()
        method(*args)
        self.seconds += time.perf_counter() - tic

    def on_run_start(self, config, seeds):
        self._timed(self.inner.on_run_start, config, seeds)

    def on_step(self, event):
        self._timed(self.inner.on_step, event)

    def on_episode(self, event):
        self._timed(self.inner.on_episode, event)

    def on_run_end(self, error):
        self._timed(self.inner.on_run_end, error)


def first_recording_seconds(folder: Path) -> float:
    """The one-time cost of the first recording in this process (lazy imports inside rerun and pyarrow)."""
    recorder = RerunRecorder(folder / "warmup.rrd", get_task("pendulum"))
    tic = time.perf_counter()
    recorder.on_run_start({}, [0])
    recorder.on_run_end(None)
    return time.perf_counter() - tic


def loop_table(args, folder: Path) -> None:
    from mbrl_mujoco.profiles import resolve_config
    from mbrl_mujoco.loop import run_cell

    config = resolve_config(args.task, args.model, profile="quick", seeds=list(range(5)), episodes=args.episodes)
    task = get_task(args.task)
    steps = config.episodes * task.horizon
    variants = {
        "plain": lambda path: None,
        "steps only": lambda path: StepsOnly(),
        "record last": lambda path: RerunRecorder(path, task),
        "record all": lambda path: RerunRecorder(path, task, episodes="all"),
    }
    walls = {name: [] for name in variants}
    cpus = {name: [] for name in variants}
    inner = {name: [] for name in variants}
    sizes = {name: [] for name in variants}
    for repeat in range(args.repeats):
        for name, make in variants.items():
            path = folder / f"{name.replace(' ', '_')}_{repeat}.rrd"
            observer = make(path)
            observers = [] if observer is None else [Timed(observer)]
            tic, cpu = time.perf_counter(), time.process_time()
            run_cell(config, observers)
            walls[name].append(time.perf_counter() - tic)
            cpus[name].append(time.process_time() - cpu)
            inner[name].append(observers[0].seconds if observers else 0.0)
            sizes[name].append(path.stat().st_size if path.exists() else 0)
            print(f"  repeat {repeat} {name}: {walls[name][-1]:.2f} s", flush=True)
    plain, plain_cpu = statistics.median(walls["plain"]), statistics.median(cpus["plain"])
    rows = []
    for name in variants:
        wall, cpu = statistics.median(walls[name]), statistics.median(cpus[name])
        own = statistics.median(inner[name])
        size = statistics.median(sizes[name])
        recorded = {"record last": task.horizon, "record all": steps}.get(name)
        rows.append(
            [
                name,
                f"{wall:.2f}",
                f"{100 * (wall - plain) / plain:+.1f}%",
                f"{cpu:.2f}",
                f"{100 * (cpu - plain_cpu) / plain_cpu:+.1f}%",
                f"{own:.3f}",
                f"{100 * own / plain:.1f}%",
                f"{size / MiB:.2f}" if recorded else "–",
                f"{size / MiB / recorded * 1000:.2f}" if recorded else "–",
            ]
        )
    print_table(
        ["variant", "wall s", "vs plain", "cpu s", "vs plain", "recorder s", "of plain wall", "file MiB", "MiB / 1000 steps"],
        rows,
        title=(
            f"{args.task} × {args.model}, quick profile, 5 seeds, {config.episodes} episodes ({steps} steps per seed), "
            f"N = {config.planner.n_sequences}, H = {config.planner.horizon}; medians of {args.repeats}"
        ),
    )


def synthetic_events(task, n_steps: int, horizon: int, runners: int, n_seeds: int, rng: np.random.Generator):
    """StepEvents of one episode: real MuJoCo states under random actions; plans = what followed, plus noise."""
    model, data = task.model, mujoco.MjData(task.model)
    qpos, qvel = task.reset_state(rng)
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(model, data)
    nstate = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    obs = np.empty((n_steps + horizon + 1, task.obs_dim))
    states, actions = np.empty((n_steps, nstate)), rng.uniform(task.act_low, task.act_high, (n_steps, task.act_dim))
    obs[0] = task.observation(data.qpos, data.qvel, data.sensordata)
    for t in range(n_steps + horizon):
        data.ctrl[:] = actions[t] if t < n_steps else 0.0
        mujoco.mj_step(model, data, nstep=task.frame_skip)
        if task.post_step is not None:
            task.post_step(data.qpos, data.qvel, task.dt)
        obs[t + 1] = task.observation(data.qpos, data.qvel, data.sensordata)
        if t < n_steps:
            mujoco.mj_getState(model, data, states[t], mujoco.mjtState.mjSTATE_FULLPHYSICS)

    def seeds(x):
        return np.repeat(x[None], n_seeds, axis=0)

    events = []
    for t in range(n_steps):
        future = obs[t + 1 : t + 1 + horizon]
        plan = Plan(
            actions=seeds(rng.uniform(task.act_low, task.act_high, (horizon, task.act_dim))),
            predicted=seeds(future + 0.01 * rng.standard_normal(future.shape)),
            epistemic=seeds(rng.uniform(0, 0.01, future.shape)),
            planned_return=np.zeros(n_seeds),
            candidate_actions=seeds(rng.uniform(task.act_low, task.act_high, (runners, horizon, task.act_dim))),
            candidate_predicted=seeds(future + 0.05 * rng.standard_normal((runners, *future.shape))),
            candidate_returns=np.zeros((n_seeds, runners)),
        )
        events.append(
            StepEvent(
                episode=0, step=t, obs=seeds(obs[t]), action=seeds(actions[t]), reward=np.zeros(n_seeds),
                next_obs=seeds(obs[t + 1]), explored=np.zeros(n_seeds, bool), plan=plan, physics=seeds(states[t]),
            )
        )
    return events


def recorder_table(args, folder: Path) -> None:
    rows = []
    for name in args.tasks:
        task = get_task(name)
        n_steps = min(task.horizon, args.steps)
        events = synthetic_events(task, n_steps, 20, 3, 5, np.random.default_rng(0))
        seconds, sizes = [], []
        for repeat in range(args.repeats):
            path = folder / f"alone_{name}_{repeat}.rrd"
            recorder = RerunRecorder(path, task, episodes="all")
            recorder.on_run_start({}, list(range(5)))
            tic = time.perf_counter()
            for event in events:
                recorder.on_step(event)
            recorder.on_episode(EpisodeEvent(episode=0, returns=np.zeros(5)))
            recorder.on_run_end(None)
            seconds.append(time.perf_counter() - tic)
            sizes.append(path.stat().st_size)
        sec, size = statistics.median(seconds), statistics.median(sizes)
        rows.append(
            [name, task.obs_dim, len(task.model.geom_bodyid), n_steps, f"{1e3 * sec / n_steps:.3f}",
             f"{size / MiB / n_steps * 1000:.2f}"]
        )
    print_table(
        ["task", "obs", "geoms", "steps", "ms / step", "MiB / 1000 steps"],
        rows,
        title=f"recorder alone, H = 20, 3 runners-up, epistemic band; medians of {args.repeats}",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="pendulum", help="task of the real run (table 1)")
    parser.add_argument("--model", default="oracle", help="model of the real run (table 1)")
    parser.add_argument("--episodes", type=int, default=2, help="episodes of the real run (the first is random)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--tasks", nargs="+", default=list(TASK_NAMES), help="tasks of table 2")
    parser.add_argument("--steps", type=int, default=500, help="recorded steps per task in table 2 (at most its horizon)")
    parser.add_argument("--skip-loop", action="store_true", help="only table 2")
    args = parser.parse_args()
    print(f"dense matmul: {matmul_gflops():.0f} GFLOP/s (float32, torch, {os.cpu_count()} cores)", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        print(f"first recording in this process (one-time imports): {first_recording_seconds(folder):.2f} s")
        recorder_table(args, folder)
        if not args.skip_loop:
            loop_table(args, folder)
    print(f"peak memory: {peak_memory_mib():.0f} MiB")


if __name__ == "__main__":
    main()
