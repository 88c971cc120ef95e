"""Which OpenGL backend MuJoCo renders with, so that rendering on a machine without a display is offscreen (EGL or
OSMesa) or a Python error, never GLFW aborting the process (`glfwGetVideoMode: Assertion 'monitor != NULL'`).

MuJoCo, gymnasium and dm_control read the backend from the environment variable MUJOCO_GL; left unset they try GLFW
first, which on a headless machine prints GLFW errors (dm_control) or aborts (gymnasium's window). A MUJOCO_GL the
user set is always kept.
"""

from __future__ import annotations

import ctypes.util
import functools
import os
import subprocess
import sys

OFFSCREEN = ("egl", "osmesa")
"""The backends that render without a display, in the order tried."""
_LIBRARIES = {"egl": "EGL", "osmesa": "OSMesa"}
DISABLED = "disable"
"""The MUJOCO_GL value under which dm_control imports without a renderer and raises RuntimeError when asked to
render."""

_PROBE = """
from mujoco.{backend} import GLContext
context = GLContext(16, 16)
context.make_current()
context.free()
"""


def has_display() -> bool:
    """Whether a window can be opened: always off Linux (macOS, Windows), on Linux with an X or Wayland display."""
    return not sys.platform.startswith("linux") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


@functools.cache
def probe(backend: str) -> str | None:
    """None when `backend` (one of OFFSCREEN) creates an OpenGL context here, else why not. The attempt runs in a
    child process: a failing OpenGL library may abort, and PyOpenGL's platform cannot change once imported."""
    if ctypes.util.find_library(_LIBRARIES[backend]) is None:
        return f"lib{_LIBRARIES[backend]} is not installed"
    env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
    try:
        done = subprocess.run([sys.executable, "-c", _PROBE.format(backend=backend)], env=env, capture_output=True,
                              text=True, timeout=60)
    except subprocess.TimeoutExpired:
        return "creating a context took more than 60 s"
    if done.returncode == 0:
        return None
    lines = done.stderr.strip().splitlines()
    return lines[-1] if lines else f"the probe exited with status {done.returncode}"


def choose_backend() -> str | None:
    """The backend MuJoCo will use: MUJOCO_GL where set; None (MuJoCo's default, GLFW) where there is a display;
    else the first of OFFSCREEN that works (`probe`), written to MUJOCO_GL so that gymnasium, dm_control and this
    process's children use it; else DISABLED, written the same way."""
    if os.environ.get("MUJOCO_GL"):  # set, and not to '' (which MuJoCo and gymnasium read as unset)
        return os.environ["MUJOCO_GL"]
    if has_display():
        return None
    backend = next((name for name in OFFSCREEN if probe(name) is None), DISABLED)
    os.environ["MUJOCO_GL"] = backend
    return backend


def available_modes(modes: tuple[str, ...]) -> list[str]:
    """The render modes of `modes` (gymnasium's names) that can work here: 'human' (a window) only with a display;
    the offscreen ones unless this is a machine without a display and without an offscreen library. Cheap: it
    looks for the libraries, it does not `probe` them."""
    gl = os.environ.get("MUJOCO_GL")
    if has_display():
        return list(modes)
    offscreen = gl not in (None, "", DISABLED) or any(ctypes.util.find_library(lib) for lib in _LIBRARIES.values())
    return [mode for mode in modes if mode != "human" and offscreen]


def check_render_mode(render_mode: str | None) -> None:
    """Make `render_mode` work here or raise RuntimeError saying why it cannot: 'human' needs a display; another
    mode on a machine without one gets an offscreen backend (`choose_backend`)."""
    if render_mode is None:
        return
    if render_mode == "human":
        if not has_display():
            raise RuntimeError("render_mode='human' opens a window, and this machine has no display (DISPLAY and "
                               "WAYLAND_DISPLAY are unset); use render_mode='rgb_array' for offscreen frames")
        return
    if choose_backend() == DISABLED:
        reasons = "; ".join(f"{name}: {probe(name)}" for name in OFFSCREEN)
        raise RuntimeError(f"render_mode={render_mode!r} needs offscreen rendering on this machine without a display, "
                           f"and no backend works ({reasons}); install EGL (libegl1) or OSMesa (libosmesa6), or set "
                           "MUJOCO_GL")
