"""Rendering on a machine without a display: gymnasium's check_env (which renders every declared mode) passes on
every registered id, dm_control renders offscreen without GLFW errors, and what cannot work is a RuntimeError,
never an abort. The checks run in child processes without DISPLAY, so that an abort fails the test instead of
killing pytest."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from mbrl_mujoco import rendering

HEADLESS = {k: v for k, v in os.environ.items()
            if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL", "PYOPENGL_PLATFORM")}

CHECK_ENV = """
import sys, warnings
import gymnasium
import mbrl_mujoco
from gymnasium.utils.env_checker import check_env

warnings.simplefilter("ignore")  # check_env's advice on unbounded observation boxes
for gym_id in sys.argv[1:]:
    env = gymnasium.make(gym_id)
    check_env(env.unwrapped)  # every mode of metadata["render_modes"], each in an environment of its own
    frame = gymnasium.make(env.spec.id, render_mode="rgb_array", width=32, height=24)
    frame.reset(seed=0)
    image = frame.render()
    assert image.shape == (24, 32, 3) and image.any(), (env.spec.id, image.shape)
    print(env.spec.id, env.metadata["render_modes"])
"""

needs_linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a display is a Linux notion here")


def run(code: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code, *args], env=HEADLESS, capture_output=True, text=True,
                          timeout=600)


def all_gym_ids() -> list[str]:
    from mbrl_mujoco.tasks import all_variants, task_class

    return [task_class(name, variant).gym_id for name, variant in all_variants()]


def offscreen_works() -> bool:
    return any(rendering.probe(name) is None for name in rendering.OFFSCREEN)


def check_env_headless(gym_ids: list[str]) -> None:
    if not offscreen_works():
        pytest.skip("neither EGL nor OSMesa works on this machine (see test_no_backend_is_a_clear_error)")
    done = run(CHECK_ENV, *gym_ids)
    assert done.returncode == 0, done.stderr[-3000:]
    checked = done.stdout.splitlines()
    assert [line.split()[0] for line in checked] == gym_ids
    assert all("'human'" not in line and "'rgb_array'" in line for line in checked)  # no window without a display


@needs_linux
def test_check_env_passes_without_a_display():
    """The two ids of the report (a gymnasium variant, a paper variant); every id in -m slow."""
    check_env_headless(["mbrl_mujoco/Pendulum-v0", "mbrl_mujoco/HopperPaper-v0"])


@needs_linux
@pytest.mark.slow
def test_check_env_passes_on_every_registered_id_without_a_display():
    check_env_headless(all_gym_ids())


@needs_linux
def test_dm_control_renders_offscreen_without_glfw_errors():
    if not offscreen_works():
        pytest.skip("neither EGL nor OSMesa works on this machine")
    done = run("""
from mbrl_mujoco.dm_envs import load
env = load("hopper", variant="paper", random=0)
env.reset()
image = env.physics.render(height=24, width=32)
assert image.shape == (24, 32, 3) and image.any()
""")
    assert done.returncode == 0, done.stderr
    assert "GLFW" not in done.stderr


@needs_linux
def test_a_window_without_a_display_is_a_clear_error():
    done = run("""
import gymnasium, mbrl_mujoco
try:
    gymnasium.make("mbrl_mujoco/Pendulum-v0", render_mode="human")
except RuntimeError as err:
    print(err)
""")
    assert done.returncode == 0, done.stderr
    assert "render_mode='human' opens a window, and this machine has no display" in done.stdout


def test_a_set_mujoco_gl_is_kept(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert rendering.choose_backend() == "osmesa"


@needs_linux
def test_an_empty_mujoco_gl_is_unset_and_check_env_still_passes(monkeypatch):
    """`MUJOCO_GL=` (as a script's `MUJOCO_GL= cmd` leaves it) reads as unset, not as a backend named ''."""
    if not offscreen_works():
        pytest.skip("neither EGL nor OSMesa works on this machine")
    monkeypatch.setitem(HEADLESS, "MUJOCO_GL", "")
    check_env_headless(["mbrl_mujoco/HopperPaper-v0"])


@needs_linux
def test_no_backend_is_a_clear_error_and_no_offscreen_modes(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "unset below")
    monkeypatch.delenv("MUJOCO_GL")  # recorded, so that the value choose_backend writes is undone
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(rendering.ctypes.util, "find_library", lambda name: None)
    rendering.probe.cache_clear()
    try:
        assert rendering.available_modes(("human", "rgb_array")) == []
        with pytest.raises(RuntimeError, match=r"needs offscreen rendering .*\(egl: libEGL is not installed; "
                                               r"osmesa: libOSMesa is not installed\); install EGL"):
            rendering.check_render_mode("rgb_array")
        assert os.environ["MUJOCO_GL"] == rendering.DISABLED  # dm_control imports, and refuses to render
    finally:
        rendering.probe.cache_clear()


def test_with_a_display_every_mode_is_offered(monkeypatch):
    monkeypatch.setenv("DISPLAY", ":0")
    assert rendering.available_modes(("human", "rgb_array")) == ["human", "rgb_array"]
    rendering.check_render_mode("human")  # no error: a window can open
