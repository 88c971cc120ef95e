"""What a result was computed on: the CPU, its vector extensions, the math libraries' builds and threads.

Floating-point results depend on these beyond the package versions: MKL and PyTorch pick their kernels by the CPU's
vector extensions (and `MKL_CBWR`, `ATEN_CPU_CAPABILITY`), and a sum split over another number of threads is
rounded in another order. Every run records `platform_info()`; two runs can be expected to agree bit for bit only
where `same_platform` holds, and statistically elsewhere (`mbrl-mujoco reproduce`).
"""

from __future__ import annotations

import os
import platform
import re
from typing import Any

VECTOR_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512dq", "avx512bw", "avx512vl", "avx512_vnni",
                "avx512_bf16", "avx512_fp16", "amx_tile", "amx_bf16")
"""The /proc/cpuinfo flags that decide which kernels MKL, oneDNN and PyTorch run."""

KERNEL_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_CBWR", "MKL_ENABLE_INSTRUCTIONS",
                    "ATEN_CPU_CAPABILITY", "OPENBLAS_CORETYPE")
"""Environment variables that change the threads or the kernels the math libraries use."""

IGNORED_FOR_SAMENESS = ("os",)
"""Entries of `platform_info` that do not change a number (the kernel release of the operating system)."""


def cpu_model() -> tuple[str, list[str]]:
    """The CPU's model name and which of VECTOR_FLAGS it has; from /proc/cpuinfo (Linux), else `platform`."""
    try:
        with open("/proc/cpuinfo") as f:
            text = f.read()
    except OSError:
        return platform.processor() or platform.machine(), []
    name = re.search(r"^model name\s*:\s*(.+)$", text, re.MULTILINE)
    vendor = re.search(r"^vendor_id\s*:\s*(.+)$", text, re.MULTILINE)
    family = re.search(r"^cpu family\s*:\s*(\d+)$", text, re.MULTILINE)
    model = re.search(r"^model\s*:\s*(\d+)$", text, re.MULTILINE)
    flags = re.search(r"^flags\s*:\s*(.+)$", text, re.MULTILINE)
    # A virtual machine may name every CPU "Intel(R) Xeon(R) Processor": the family and model numbers tell them apart.
    label = " ".join(m.group(1).strip() for m in (vendor, name) if m)
    if family and model:
        label += f" (family {family.group(1)}, model {model.group(1)})"
    have = set(flags.group(1).split()) if flags else set()
    return label or platform.machine(), [flag for flag in VECTOR_FLAGS if flag in have]


def torch_build() -> dict[str, Any]:
    """PyTorch's BLAS and its version, the CPU kernels it dispatches to, and its thread counts."""
    import torch

    config = torch.__config__.show()
    blas = re.search(r"BLAS_INFO=(\w+)", config)
    mkl = re.search(r"Math Kernel Library Version ([\w.]+)", config)
    return {
        "blas": (blas.group(1) if blas else "unknown") + (f" {mkl.group(1)}" if mkl else ""),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "threads": torch.get_num_threads(),
        "interop_threads": torch.get_num_interop_threads(),
    }


def numpy_blas() -> str:
    """numpy's BLAS as its build names it (with its version), 'unknown' where numpy cannot say."""
    import numpy as np

    try:
        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
        return f"{blas.get('name', 'unknown')} {blas.get('version', '')}".strip()
    except (TypeError, KeyError, AttributeError):  # numpy < 1.25 has no mode="dicts"
        return "unknown"


def platform_info() -> dict[str, Any]:
    """This process's platform as it computes now: CPU, vector extensions, builds, threads and the variables that
    choose kernels (those not set are left out). JSON-ready."""
    cpu, flags = cpu_model()
    return {
        "cpu": cpu,
        "cpu_flags": flags,
        "machine": platform.machine(),
        "python": platform.python_version(),
        "libc": " ".join(platform.libc_ver()).strip(),  # the maths library that MuJoCo's sines and cosines use
        "os": platform.platform(),
        "torch": torch_build(),
        "numpy_blas": numpy_blas(),
        "environment": {name: os.environ[name] for name in KERNEL_VARIABLES if name in os.environ},
    }


def platform_differences(a: dict[str, Any] | None, b: dict[str, Any] | None) -> list[str]:
    """What differs between two recorded platforms in an entry that can change a result, one 'entry: a → b' each
    (nested entries as 'torch.threads'); ['platform not recorded'] when either is missing (a run stored before
    platforms were recorded)."""
    if not a or not b:
        return ["platform not recorded"]
    differences = []
    for key in sorted(set(a) | set(b)):
        x, y = a.get(key), b.get(key)
        if key in IGNORED_FOR_SAMENESS or x == y:
            continue
        if isinstance(x, dict) and isinstance(y, dict):
            differences += [f"{key}.{k}: {x.get(k)} → {y.get(k)}" for k in sorted(set(x) | set(y)) if x.get(k) != y.get(k)]
        else:
            differences.append(f"{key}: {x} → {y}")
    return differences


def same_platform(a: dict[str, Any] | None, b: dict[str, Any] | None) -> bool:
    """Whether two recorded platforms compute the same numbers as far as is known: equal in every entry that can
    change a result. An unrecorded platform (None) is never the same."""
    return not platform_differences(a, b)


NOT_RECORDED = "not recorded"
"""`describe` of a run stored before platforms were recorded."""


def describe(info: dict[str, Any] | None) -> str:
    """One line: 'CPU [flags]; torch BLAS, kernels, N threads'; NOT_RECORDED for None."""
    if not info:
        return NOT_RECORDED
    torch_ = info.get("torch", {})
    extensions = ", ".join(info.get("cpu_flags", [])) or "no vector extensions recorded"
    # sorted: a stored platform is canonical JSON, this process's own lists its variables as they were set
    env = "".join(f", {k}={v}" for k, v in sorted(info.get("environment", {}).items()))
    return (f"{info.get('cpu', '?')} [{extensions}]; torch {torch_.get('blas', '?')}, "
            f"{torch_.get('cpu_capability', '?')} kernels, {torch_.get('threads', '?')} threads{env}")
