"""What a run records of the machine it computed on, and when two records count as the same platform."""

import json
import os
import subprocess
import sys

from mbrl_mujoco.machine import describe, platform_differences, platform_info, same_platform


def test_the_platform_names_the_cpu_its_vector_extensions_the_blas_and_the_threads():
    info = platform_info()
    assert info["cpu"] and info["machine"] and info["python"]
    assert set(info["cpu_flags"]) <= {"sse4_2", "avx", "avx2", "fma", "avx512f", "avx512dq", "avx512bw", "avx512vl",
                                      "avx512_vnni", "avx512_bf16", "avx512_fp16", "amx_tile", "amx_bf16"}
    assert info["torch"]["blas"] and info["torch"]["threads"] >= 1
    line = describe(info)
    assert info["cpu"] in line and f"{info['torch']['threads']} threads" in line
    assert describe(None) == "not recorded"


def test_kernel_choices_and_threads_are_recorded_as_this_process_computes():
    """A variable that picks MKL's kernels is recorded, and the threads are the ones set, not the machine's cores;
    either makes another platform. Only the operating system's release does not."""
    chosen = "AVX2" if os.environ.get("MKL_CBWR") != "AVX2" else "COMPATIBLE"
    code = ("import json, sys; from mbrl_mujoco.grid import set_threads; from mbrl_mujoco.machine import platform_info;"
            "set_threads(1); json.dump(platform_info(), sys.stdout)")
    other = json.loads(subprocess.run([sys.executable, "-c", code], env={**os.environ, "MKL_CBWR": chosen},
                                      capture_output=True, text=True, check=True).stdout)
    assert other["environment"]["MKL_CBWR"] == chosen and other["torch"]["threads"] == 1
    here = platform_info()
    assert f"environment.MKL_CBWR: {here['environment'].get('MKL_CBWR')} → {chosen}" in platform_differences(here, other)
    assert not same_platform(here, {**here, "torch": {**here["torch"], "threads": here["torch"]["threads"] + 1}})
    assert same_platform(here, {**here, "os": "another kernel release"})
    assert not same_platform(here, {**here, "cpu_flags": here["cpu_flags"][:-1]})
    assert not same_platform(here, None) and not same_platform(None, None)
    assert platform_differences(here, None) == ["platform not recorded"]
