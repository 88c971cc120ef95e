"""The command line parses and prints --help without importing the heavy libraries, and its names match the
registries that hold the classes."""

import json
import subprocess
import sys

import pytest

from mbrl_mujoco import names
from mbrl_mujoco.cli import COMMANDS

HEAVY = ("torch", "mujoco", "matplotlib", "rerun", "gymnasium", "dm_control", "scipy", "numpy", "pybullet", "ray")

PROBE = """
import contextlib, io, json, sys
from mbrl_mujoco.cli import main
with contextlib.redirect_stdout(io.StringIO()) as out:
    try:
        main(sys.argv[1:])
    except SystemExit as stop:
        code = stop.code
print(json.dumps({"code": code, "help": out.getvalue(), "loaded": [m for m in %r if m in sys.modules]}))
""" % (HEAVY,)


def probe(*argv: str) -> dict:
    done = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


@pytest.mark.parametrize("argv", [("--help",), *((name, "--help") for name in COMMANDS)], ids=" ".join)
def test_help_imports_no_heavy_library(argv):
    result = probe(*argv)
    assert result["code"] == 0 and "usage: mbrl-mujoco" in result["help"]
    assert result["loaded"] == [], f"`mbrl-mujoco {' '.join(argv)}` imported {result['loaded']}"


def test_import_mbrl_mujoco_is_light_and_still_registers_the_gymnasium_ids():
    code = """
import sys
import mbrl_mujoco
assert "gymnasium" not in sys.modules and "torch" not in sys.modules, sorted(sys.modules)
import gymnasium
env = gymnasium.make("mbrl_mujoco/PendulumPaper-v0")
print(env.spec.max_episode_steps)
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["200"]


def test_gymnasium_imported_first_then_mbrl_mujoco_registers_at_once():
    code = "import gymnasium, mbrl_mujoco; print('mbrl_mujoco/Hopper-v0' in gymnasium.registry)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.split() == ["True"], done.stderr


def test_names_match_the_registries():
    from mbrl_mujoco.models import ENTRY_POINTS, MODELS
    from mbrl_mujoco.profiles import variant_settings
    from mbrl_mujoco.sim import SIMULATORS

    assert names.MODEL_NAMES == tuple(MODELS)
    assert names.MODEL_ENTRY_POINTS == ENTRY_POINTS
    assert names.BACKENDS == tuple(SIMULATORS)
    for variant in names.VARIANTS:
        variant_settings(variant, "pendulum", "det_nn")  # a known variant: no ValueError
