"""Throughput of the learnt models at the paper's sizes: one planning prediction and one training epoch per task.

    python -m benchmarks.model_throughput                      # every learnt model × every task, 1 seed
    python -m benchmarks.model_throughput --quick              # three tasks, fewer repeats (about a minute)
    python -m benchmarks.model_throughput --tasks half_cheetah --models concrete_dropout --seeds 5

Per (model, task) it prints:
- predict: the median time of one `predict(…, variance=False)` for 500 sequences (the planner's call, made H
  times per control step); rows = 500 × T for concrete dropout, 500 × E for the ensembles, per seed;
- train epoch: the time of one training pass over a full 2000-transition buffer (`fit` with max_epochs = 1:
  1800 rows in minibatches of 32 with forward, backward and Adam, then the 200-row validation pass);
- GFLOP/s of each, counting 2·fan_in·fan_out per row and dense layer (×3 for forward + backward in training),
  and that rate as a fraction of the dense matmul rate (1024² product, same dtype and device) measured just
  before the case. On the CPU both rates are FLOPs per second of this process's CPU time: on a shared machine
  wall time measures the queue for the cores, CPU time the work (run with --threads 1 there, since idle OpenMP
  threads spin and inflate CPU time). On CUDA, where CPU time does not see the kernels, both use wall time;
- the peak resident memory during the case (CPU: sampled from /proc; CUDA: torch's peak allocation).
The GP (when models/gp.py exists) is timed the same way; its FLOP rate is not counted ("–").
"""

from __future__ import annotations

import argparse
import threading
import time
from dataclasses import replace

import torch

from benchmarks._common import peak_memory_mib, print_table, timing
from mbrl_mujoco.config import ModelConfig, TrainConfig
from mbrl_mujoco.profiles import paper_hidden
from mbrl_mujoco.models import LEARNT_MODELS, model_class
from mbrl_mujoco.models.concrete_dropout import ConcreteDropoutNN
from mbrl_mujoco.tasks import TASK_NAMES, get_task

QUICK_TASKS = ("pendulum", "reacher", "half_cheetah")
SEQUENCES, BUFFER, MEMBERS, MC_SAMPLES = 500, 2000, 5, 20


def task_dims(name: str) -> tuple[int, int]:
    """(obs_dim, act_dim) of the task."""
    task = get_task(name)
    return task.obs_dim, task.act_dim


def model_config(model: str, task: str) -> ModelConfig:
    return ModelConfig(model, hidden=paper_hidden(task, model), members=MEMBERS, mc_samples=MC_SAMPLES)


def dense_flops_per_row(model, *, training: bool) -> float:
    """FLOPs of one row through every dense layer of one member (or one MC pass); None for models without layers."""
    sizes = getattr(model, "sizes", None)
    if sizes is None:
        return None
    if not training and isinstance(model, ConcreteDropoutNN):
        sizes = sizes[:-1]  # the planner's path skips the log-variance head
    return 2.0 * sum(fan_in * fan_out for fan_in, fan_out in sizes)


def rows_per_query(model) -> int:
    """How many network rows one query row costs: E members, T passes, or 1."""
    if isinstance(model, ConcreteDropoutNN):
        return model.config.mc_samples
    return getattr(model, "members", 1)


class PeakMemory:
    """Peak memory while the block runs, in MiB: CUDA's peak allocation, or on the CPU the resident set sampled
    every few milliseconds (getrusage only knows the whole process's peak)."""

    def __init__(self, device: torch.device):
        self.device, self.peak, self._stop = device, 0.0, threading.Event()

    def __enter__(self):
        if self.device.type == "cuda":
            torch.cuda.reset_peak_memory_stats(self.device)
        else:
            self._thread = threading.Thread(target=self._sample, daemon=True)
            self._thread.start()
        return self

    def _sample(self):
        while not self._stop.is_set():
            self.peak = max(self.peak, _rss_mib())
            time.sleep(0.005)

    def __exit__(self, *exc):
        if self.device.type == "cuda":
            self.peak = torch.cuda.max_memory_allocated(self.device) / 2**20
        else:
            self._stop.set()
            self._thread.join()
            self.peak = max(self.peak, _rss_mib())


def _rss_mib() -> float:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * 4096 / 2**20
    except OSError:
        return peak_memory_mib()


def seconds(t, device: torch.device) -> float:
    """The time that rates are computed from: CPU seconds on the CPU, wall seconds on a GPU."""
    return t.wall if device.type == "cuda" else t.cpu


def matmul_rate(device: torch.device, dtype: torch.dtype, n: int = 1024) -> float:
    """Dense `n × n` product GFLOP/s, timed like the models (`seconds`)."""
    g = torch.Generator().manual_seed(0)
    a, b = (torch.randn(n, n, generator=g).to(device=device, dtype=dtype) for _ in range(2))
    return 2.0 * n**3 / seconds(timing(lambda: a @ b, repeats=15, warmup=3), device) / 1e9


def bench_case(model_name: str, task: str, *, seeds: int, device, dtype, repeats: int) -> list[str]:
    # The matmul rate is measured right before each case: on a shared machine the load changes within a run.
    rate = matmul_rate(device, dtype)
    obs_dim, act_dim = task_dims(task)
    in_dim = obs_dim + act_dim
    g = torch.Generator().manual_seed(0)
    inputs = torch.randn(seeds, BUFFER, in_dim, generator=g, dtype=dtype).to(device)
    targets = (0.1 * torch.randn(seeds, BUFFER, obs_dim, generator=g, dtype=dtype)).to(device)
    queries = torch.randn(seeds, SEQUENCES, in_dim, generator=g, dtype=dtype).to(device)
    config = model_config(model_name, task)
    generators = [torch.Generator().manual_seed(s) for s in range(seeds)]
    with PeakMemory(device) as memory:
        model = model_class(model_name)(
            in_dim=in_dim, out_dim=obs_dim, config=config, generators=generators, device=device, dtype=dtype
        )
        model.config = replace(config, train=TrainConfig(max_epochs=1))
        model.fit(inputs, targets)  # warm-up (first-touch allocations), then timed epochs
        train = timing(lambda: model.fit(inputs, targets), repeats=max(1, repeats // 2), warmup=0)
        predict = timing(lambda: model.predict(queries, variance=False), repeats=repeats)
    train_s, predict_s = seconds(train, device), seconds(predict, device)
    per_row = dense_flops_per_row(model, training=False)
    rows = seeds * SEQUENCES * rows_per_query(model)
    if per_row is None:
        predict_rate = train_rate = None
    else:
        members = getattr(model, "members", 1)
        n_val = round(0.1 * BUFFER)
        train_flops = seeds * members * dense_flops_per_row(model, training=True) * (3 * (BUFFER - n_val) + n_val)
        predict_rate, train_rate = per_row * rows / predict_s / 1e9, train_flops / train_s / 1e9
    hidden = "×".join(map(str, (len(config.hidden), config.hidden[0]))) if config.hidden else "–"

    def fmt(v):
        return "–" if v is None else f"{v:.1f}"

    def frac(v):
        return "–" if v is None else f"{100 * v / rate:.0f}%"

    return [
        model_name, task, hidden, f"{rate:.1f}", f"{rows:,}",
        f"{1e3 * predict.wall:.2f}", f"{1e3 * predict.cpu:.2f}", fmt(predict_rate), frac(predict_rate),
        f"{1e3 * train.wall:.0f}", f"{1e3 * train.cpu:.0f}", fmt(train_rate), frac(train_rate), f"{memory.peak:.0f}",
    ]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK_TASKS)}; fewer repeats")
    parser.add_argument("--tasks", default=None, help=f"comma-separated, from {', '.join(TASK_NAMES)}")
    parser.add_argument("--models", default=",".join(LEARNT_MODELS), help="comma-separated model names")
    parser.add_argument("--seeds", type=int, default=1, help="seeds S batched in each call (the benchmark uses 5)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    parser.add_argument("--repeats", type=int, default=None, help="timed calls per prediction (median)")
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's choice)")
    args = parser.parse_args(argv)

    tasks = args.tasks.split(",") if args.tasks else (QUICK_TASKS if args.quick else TASK_NAMES)
    unknown = [t for t in tasks if t not in TASK_NAMES]
    if unknown:
        parser.error(f"unknown task(s) {unknown}; valid: {', '.join(TASK_NAMES)}")
    device, dtype = torch.device(args.device), getattr(torch, args.dtype)
    if args.threads:
        torch.set_num_threads(args.threads)
    repeats = args.repeats or (3 if args.quick else 5)

    models, skipped = [], []
    for name in args.models.split(","):
        try:
            model_class(name)
            models.append(name)
        except ImportError as error:  # another engineer's model that has not landed yet
            skipped.append(f"{name} ({error})")
    rows = [bench_case(m, t, seeds=args.seeds, device=device, dtype=dtype, repeats=repeats)
            for t in tasks for m in models]
    clock = "wall" if device.type == "cuda" else "CPU"
    title = (
        f"Model throughput, S = {args.seeds} seed(s), {args.dtype} on {device}, {torch.get_num_threads()} thread(s); "
        f"rates per {clock} second; 'matmul' is the dense 1024² product measured just before each row"
    )
    header = ["model", "task", "hidden", "matmul GFLOP/s", "rows/predict", "predict ms", "cpu ms", "GFLOP/s",
              "of matmul", "train epoch ms", "cpu ms", "GFLOP/s", "of matmul", "peak MiB"]
    print_table(header, rows, title=title)
    if skipped:
        print("skipped (not importable): " + "; ".join(skipped))


if __name__ == "__main__":
    main()
