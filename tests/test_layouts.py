"""Observation layouts checked by name through dm_control's named indexing, a route independent of the tasks' own
address look-ups: each task's observation must equal the quantities its docstring table names. And the package's
layout: the checkout finds its tasks without an editable install, and the leaf modules import no registry."""

from __future__ import annotations

import ast
import os
from importlib import resources

import numpy as np
import pytest
from dm_control import mujoco as dm_mujoco

from mbrl_mujoco.tasks import TASK_NAMES, get_task


def _pendulum(p):
    q = p.named.data.qpos["hinge"]
    return [np.cos(q), np.sin(q), p.named.data.qvel["hinge"]]


def _inverted_pendulum(p):
    qpos, qvel = p.named.data.qpos, p.named.data.qvel
    return [qpos["slider"], qpos["hinge"], qvel["slider"], qvel["hinge"]]


def _inverted_double_pendulum(p):
    qpos, qvel = p.named.data.qpos, p.named.data.qvel
    angles = qpos[["hinge", "hinge2"]]
    speeds = np.clip(qvel[["slider", "hinge", "hinge2"]], -10, 10)
    # The limit sensor reads a magnitude; the observation signs it as the force acting on the cart.
    force = -np.sign(qpos["slider"]) * p.named.data.sensordata["slider_limit"]
    return [qpos["slider"], np.sin(angles), np.cos(angles), speeds, np.clip(force, -10, 10)]


def _reacher(p):
    qpos, qvel = p.named.data.qpos, p.named.data.qvel
    arm = qpos[["shoulder", "elbow"]]
    tip = p.named.data.site_xpos["fingertip"] - p.named.data.site_xpos["target"]
    return [np.cos(arm), np.sin(arm), qpos[["target_x", "target_y"]], qvel[["shoulder", "elbow"]], tip[:2]]


def _hopper(p):
    joints = ["rootz", "rooty", "thigh", "leg", "foot"]
    return [p.named.data.qpos[joints], np.clip(p.named.data.qvel[["rootx", *joints]], -10, 10)]


def _half_cheetah(p):
    joints = ["rootz", "rooty", "bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"]
    return [p.named.data.qpos[joints], p.named.data.qvel[["rootx", *joints]]]


BY_NAME = {
    "pendulum": _pendulum,
    "inverted_pendulum": _inverted_pendulum,
    "inverted_double_pendulum": _inverted_double_pendulum,
    "reacher": _reacher,
    "hopper": _hopper,
    "half_cheetah": _half_cheetah,
}


def test_every_task_has_a_named_layout():
    assert set(BY_NAME) == set(TASK_NAMES)


@pytest.mark.parametrize("name", TASK_NAMES)
def test_observation_equals_the_named_quantities(name):
    task = get_task(name)
    physics = dm_mujoco.Physics.from_xml_path(str(resources.files("mbrl_mujoco.tasks") / task.xml_file))
    rng = np.random.default_rng(7)
    for _ in range(5):
        qpos, qvel = task.reset_state(rng)
        with physics.reset_context():
            physics.data.qpos[:] = qpos + rng.uniform(-0.5, 0.5, qpos.shape)
            physics.data.qvel[:] = qvel + rng.normal(0, 3, qvel.shape)
        for _ in range(10):
            physics.set_control(rng.uniform(task.act_low, task.act_high))
            physics.step()
        physics.forward()  # fresh derived quantities (site positions, limit force) for the current state
        data = physics.data
        ours = task.observation(data.qpos, data.qvel, data.sensordata)
        expected = np.concatenate([np.atleast_1d(np.asarray(v, dtype=float)) for v in BY_NAME[name](physics)])
        assert ours.shape == (task.obs_dim,)
        np.testing.assert_allclose(ours, expected, rtol=1e-12, atol=1e-12)


def test_the_checkout_imports_its_tasks_and_viz_without_an_editable_install(tmp_path):
    """Run from the checkout after a plain `pip install .`, the checkout's mbrl_mujoco shadows the installed one:
    its tasks/ and viz/ (installed as mbrl_mujoco.tasks and .viz) must still be found (the editable finder, which
    maps them for a development install, is removed here)."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    code = ("import sys; sys.meta_path[:] = [f for f in sys.meta_path if '__editable__' not in "
            "getattr(f, '__module__', type(f).__module__)]; "
            f"sys.path.insert(0, {str(root)!r}); "
            "import mbrl_mujoco.tasks, mbrl_mujoco.viz.tables; "
            "print(mbrl_mujoco.tasks.__file__, mbrl_mujoco.tasks.TASK_NAMES[0])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [str(root / "tasks" / "__init__.py"), "pendulum"]


def test_a_non_editable_install_records_its_git_revision(tmp_path):
    """`pip install .` builds a copy with no git beside it: the build records the revision (setup.py), and the store
    reads it from there (`results.git_revision`)."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    if shutil.which("git") is None or subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"],
                                                     capture_output=True).returncode != 0:
        pytest.skip("not a git checkout")
    source = tmp_path / "source"  # a copy, so that the build's own files stay out of the checkout
    subprocess.run(["git", "clone", "-q", "--no-hardlinks", str(root), str(source)], check=True, timeout=120)
    head = subprocess.run(["git", "-C", str(source), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--target",
                    str(tmp_path / "site"), str(source)], check=True, capture_output=True, timeout=300)
    shutil.rmtree(source)  # the installed copy alone is left
    code = "from mbrl_mujoco.results import git_revision; print(git_revision())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=120,
                         env={**os.environ, "PYTHONPATH": str(tmp_path / "site")})
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-1] == head


def _imported_modules(path) -> set[str]:
    """The modules a source file imports, at any depth (lazy imports inside functions included)."""
    tree = ast.parse(open(path).read())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            out.add(node.module)
    return out


@pytest.mark.parametrize("module, allowed", [
    ("config", set()),  # a leaf: the registries' configuration, importing none of them
    ("results", {"mbrl_mujoco.config", "mbrl_mujoco.events", "mbrl_mujoco.machine"}),  # names, not classes
])
def test_leaf_modules_import_no_registry(module, allowed):
    imported = _imported_modules(resources.files("mbrl_mujoco") / f"{module}.py")
    ours = {name for name in imported if name.startswith("mbrl_mujoco")}
    assert ours <= allowed, f"mbrl_mujoco/{module}.py imports {sorted(ours - allowed)}"
