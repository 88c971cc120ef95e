"""Shared helpers for the benchmark scripts: the machine's dense matmul rate, a median timer, peak memory, tables.

Every benchmark prints its numbers beside `matmul_gflops()`, so that figures from different machines can be
compared as fractions of what the machine's dense matrix product achieves.

    from benchmarks._common import matmul_gflops, median_time, peak_memory_mib, print_table, timing

    seconds = median_time(lambda: model.predict(x), repeats=5)  # or timing(...) for (wall, cpu) seconds
    print_table(["model", "ms"], [["det_nn", f"{1e3 * seconds:.2f}"]], title=f"{matmul_gflops():.0f} GFLOP/s")

Run benchmark scripts from the repository root as modules (`python -m benchmarks.sim_throughput`), so that
`benchmarks._common` is importable.
"""

from __future__ import annotations

import resource
import statistics
import sys
import time
from typing import Callable, NamedTuple, Sequence

import torch


class Timing(NamedTuple):
    """Median seconds per call: `wall` (wall clock) and `cpu` (this process's CPU time, all its threads summed)."""

    wall: float
    cpu: float


def timing(fn: Callable[[], object], *, repeats: int = 5, warmup: int = 1) -> Timing:
    """Median wall-clock and CPU seconds of `repeats` calls of `fn()`, after `warmup` untimed calls.

    Medians, not means or minima, because the machine is shared: they ignore the occasional stall. CPU time is
    what to compare when other processes compete for the cores (wall time then grows, CPU time much less); for a
    multi-threaded `fn` it sums the threads. CUDA work is synchronised before each clock reading.
    """
    if repeats < 1:
        raise ValueError(f"repeats must be at least 1, got {repeats}")
    for _ in range(warmup):
        fn()
    walls, cpus = [], []
    for _ in range(repeats):
        _sync()
        wall, cpu = time.perf_counter(), time.process_time()
        fn()
        _sync()
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    return Timing(statistics.median(walls), statistics.median(cpus))


def median_time(fn: Callable[[], object], *, repeats: int = 5, warmup: int = 1) -> float:
    """Median wall-clock seconds of `repeats` calls of `fn()` after `warmup` untimed ones (`timing(...).wall`)."""
    return timing(fn, repeats=repeats, warmup=warmup).wall


def matmul_gflops(
    n: int = 1024, *, dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu", repeats: int = 5
) -> float:
    """Measured dense matrix-product rate in GFLOP/s: the median time of an `n × n` by `n × n` product (2n³ FLOPs)
    with torch on `device` in `dtype`, using torch's current thread count."""
    generator = torch.Generator().manual_seed(0)
    a, b = (torch.randn(n, n, generator=generator).to(device=device, dtype=dtype) for _ in range(2))
    seconds = median_time(lambda: a @ b, repeats=repeats, warmup=2)
    return 2.0 * n**3 / seconds / 1e9


def peak_memory_mib() -> float:
    """Peak resident memory of this process so far, in MiB (resource.getrusage; Linux reports KiB, macOS bytes)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (2**20 if sys.platform == "darwin" else 2**10)


def print_table(header: Sequence[str], rows: Sequence[Sequence[object]], *, title: str | None = None) -> str:
    """Print `rows` under `header` as an aligned plain-text (markdown-compatible) table, and return the text.
    Cells are printed with str(); format numbers before passing them in."""
    cells = [[str(c) for c in header]] + [[str(c) for c in row] for row in rows]
    if any(len(row) != len(header) for row in cells):
        raise ValueError(f"every row must have {len(header)} cells, like the header {list(header)}")
    widths = [max(len(row[i]) for row in cells) for i in range(len(header))]

    def line(row: Sequence[str]) -> str:
        return "| " + " | ".join(c.rjust(w) if _numeric(c) else c.ljust(w) for c, w in zip(row, widths)) + " |"

    lines = ([title, ""] if title else []) + [line(cells[0]), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    lines += [line(row) for row in cells[1:]]
    text = "\n".join(lines)
    print(text, flush=True)
    return text


def _numeric(cell: str) -> bool:
    try:
        float(cell.replace(",", "").rstrip("%x"))
        return True
    except ValueError:
        return False


def _sync() -> None:
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        torch.cuda.synchronize()
