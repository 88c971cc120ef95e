"""The PyBullet backend: agreement with MuJoCo where the engines should agree, and MujocoSim's interface semantics."""

from __future__ import annotations

import sys
from importlib import resources

import mujoco
import numpy as np
import pytest

from mbrl_mujoco.sim import make_sim
from mbrl_mujoco.sim.pybullet_sim import INSTALL_HINT, flat_mjcf
from mbrl_mujoco.tasks import all_variants, get_task

pytest.importorskip("pybullet")


def _rngs(*seeds: int) -> list[np.random.Generator]:
    return [np.random.default_rng(s) for s in seeds]


def _random_actions(task, seed: int, shape: tuple[int, ...]) -> np.ndarray:
    return np.random.default_rng(seed).uniform(task.act_low, task.act_high, size=(*shape, task.act_dim))


def _mujoco_with_pybullets_integrator(task) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The task's model integrated as PyBullet integrates: semi-implicit Euler with explicit damping."""
    model = mujoco.MjModel.from_xml_path(str(resources.files("mbrl_mujoco.tasks") / task.xml_file))
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    return model, mujoco.MjData(model)


# ------------------------------------------------------------------------------------- agreement with MuJoCo


def test_pendulum_agrees_with_mujoco_over_50_steps():
    """Same model, same integrator (one semi-implicit Euler step per control step), no constraints, the same speed
    clip: the engines differ only in the order of floating-point operations. Observed 1e-14 after 50 steps; the
    bound 1e-9 leaves room for that rounding to grow, and is far below any physical difference (a model difference
    of 1e-6 in mass or length shows up at 1e-6)."""
    task = get_task("pendulum")
    pb, mj = make_sim(task, 4, "pybullet"), make_sim(task, 4, "mujoco")
    np.testing.assert_array_equal(pb.reset(_rngs(0, 1, 2, 3)), mj.reset(_rngs(0, 1, 2, 3)))
    actions = _random_actions(task, 7, (50, 4))
    for a in actions:
        np.testing.assert_allclose(pb.step(a), mj.step(a), rtol=0, atol=1e-9)
    assert np.abs(pb.get_state()[:, pb.layout.qvel]).max() <= task.max_speed  # the clip was applied


def _balancing_actions(task, model, data, qpos, qvel, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Actions of a PD balancing controller run on MuJoCo, and MuJoCo's observations: the cart and pole stay
    far from their limits, so the comparison is of free dynamics (limits are soft in MuJoCo, hard in PyBullet)."""
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(model, data)
    actions, observations = np.empty((steps, 1)), np.empty((steps, task.obs_dim))
    for t in range(steps):
        x, theta, x_dot, theta_dot = task.observation(data.qpos, data.qvel, data.sensordata)
        actions[t] = np.clip(0.01 * (400 * theta + 60 * theta_dot + 10 * x + 20 * x_dot), -3, 3)
        data.ctrl[:] = actions[t]
        mujoco.mj_step(model, data, nstep=task.frame_skip)
        observations[t] = task.observation(data.qpos, data.qvel, data.sensordata)
    return actions, observations


def test_inverted_pendulum_agrees_with_mujoco_over_50_steps():
    """Two bounds over 50 steps (2 s) from the same reset state under the same (balancing) actions.

    1. Against MuJoCo integrating the same model as PyBullet does (semi-implicit Euler, explicit damping): the
       engines then solve the same equations, and differ by PyBullet's single-precision reading of body frames
       (about 1e-8 m) amplified by the upright pole's instability; 1e-6 bounds that with margin (observed ~1e-9).
    2. Against the task as it is (RK4): PyBullet can be no closer than its integrator allows, so the bound is
       MuJoCo's own Euler-vs-RK4 difference at each step plus the tolerance of (1).
    """
    task = get_task("inverted_pendulum")
    qpos, qvel = task.reset_state(np.random.default_rng(3))
    euler_model, euler_data = _mujoco_with_pybullets_integrator(task)
    actions, euler_obs = _balancing_actions(task, euler_model, euler_data, qpos, qvel, 50)
    assert np.abs(euler_obs[:, :2]).max() < 0.1  # far from the rail's ±1 m and the hinge's ±90°

    pb = make_sim(task, 1, "pybullet")
    pb.set_state(pb.state_row(qpos, qvel)[None])
    pb_obs = pb.rollout(pb.get_state(), actions[None])[0]
    np.testing.assert_allclose(pb_obs, euler_obs, rtol=0, atol=1e-6)

    mj = make_sim(task, 1, "mujoco")
    mj.reset(_rngs(3))
    rk4_obs = mj.rollout(mj.get_state(), actions[None])[0]
    integrator_error = np.abs(euler_obs - rk4_obs)
    assert integrator_error.max() > 1e-4  # the bound is not vacuous: the integrators do differ
    assert (np.abs(pb_obs - rk4_obs) <= integrator_error + 1e-6).all()


@pytest.mark.parametrize("name", ["reacher", "half_cheetah"])
def test_armature_emulation_matches_mujoco_free_dynamics(name):
    """Armature has no PyBullet counterpart; the emulated torques must give MuJoCo's (M + A) q̈ = τ − c exactly
    where no contact or limit acts: one control step from mid-range joints, in the air, against MuJoCo integrating
    the same way. (Reacher's link inertias are 1000 × smaller than its armature, so any error would show.)"""
    task = get_task(name)
    model, data = _mujoco_with_pybullets_integrator(task)
    qpos, qvel = model.qpos0.copy(), np.random.default_rng(0).normal(0, 0.3, model.nv)
    if name == "half_cheetah":
        qpos[model.joint("rootz").qposadr[0]] += 1.0  # off the floor
    data.qpos[:], data.qvel[:] = qpos, qvel
    action = _random_actions(task, 1, ())
    data.ctrl[:] = action
    mujoco.mj_step(model, data, nstep=task.frame_skip)
    pb = make_sim(task, 1, "pybullet")
    pb.set_state(pb.state_row(qpos, qvel)[None])
    np.testing.assert_allclose(pb.step(action[None])[0], task.observation(data.qpos, data.qvel, data.sensordata), atol=1e-6)


def test_hopper_height_reads_as_on_mujoco_while_pybullet_itself_reads_zero():
    """DESIGN §3's hopper height: PyBullet ignores rootz's ref = 1.25, so its own joint reading is ~0 for the hopper
    standing still, while this backend's observation 0 (PyBullet's reading + qpos0) reads MuJoCo's 1.25."""
    task = get_task("hopper")
    pb, mj = make_sim(task, 1, "pybullet"), make_sim(task, 1, "mujoco")
    pb.reset(_rngs(0)), mj.reset(_rngs(0))
    rootz = task.model.joint("rootz").qposadr[0]
    for _ in range(5):
        obs_pb, obs_mj = pb.step(np.zeros((1, 3))), mj.step(np.zeros((1, 3)))
    assert abs(obs_pb[0, task.obs.height] - 1.25) < 0.02
    assert abs(obs_pb[0, task.obs.height] - obs_mj[0, task.obs.height]) < 2e-3
    np.testing.assert_allclose(pb.engine_qpos()[0, rootz], obs_pb[0, task.obs.height] - 1.25, atol=1e-12)
    assert abs(pb.engine_qpos()[0, rootz]) < 0.02


def test_limit_force_sensor_pushes_back_like_mujocos():
    """The double pendulum's observed rail-limit force: 0 away from the limit, and with the cart driven into the
    upper limit the same sign as on MuJoCo (toward −x) and clipped to −10 on both."""
    task = get_task("inverted_double_pendulum")
    pb, mj = make_sim(task, 1, "pybullet"), make_sim(task, 1, "mujoco")
    obs_pb, obs_mj = pb.reset(_rngs(0)), mj.reset(_rngs(0))
    assert obs_pb[0, task.obs.constraint_force] == 0.0
    first = pb.step(np.zeros((1, 1)))
    assert abs(first[0, task.obs.constraint_force]) < 1e-6
    for _ in range(15):
        obs_pb, obs_mj = pb.step(np.ones((1, 1))), mj.step(np.ones((1, 1)))
    assert obs_pb[0, task.obs.x] > 0.98 and obs_mj[0, task.obs.x] > 0.98
    assert obs_pb[0, task.obs.constraint_force] == obs_mj[0, task.obs.constraint_force] == -10.0


# -------------------------------------------------------------------------------------- interface semantics


@pytest.mark.parametrize("name, variant", all_variants())
def test_every_task_resets_and_steps_with_finite_observations(name, variant):
    task = get_task(name, variant)
    sim = make_sim(task, 2, "pybullet")
    obs = sim.reset(_rngs(0, 1))
    assert obs.shape == (2, task.obs_dim) and np.isfinite(obs).all()
    for a in _random_actions(task, 2, (10, 2)):
        obs = sim.step(a)
        assert obs.shape == (2, task.obs_dim) and np.isfinite(obs).all()
    assert sim.get_state().shape == (2, sim.nstate)
    assert sim.get_state()[0, sim.layout.time] == pytest.approx(10 * task.dt)


@pytest.mark.parametrize("name", ["hopper", "inverted_double_pendulum"])
def test_copies_stepped_together_equal_copies_stepped_alone(name):
    task = get_task(name)
    actions = _random_actions(task, 3, (15, 3))
    together = make_sim(task, 3, "pybullet")
    together.reset(_rngs(10, 11, 12))
    joint = np.stack([together.step(a) for a in actions], axis=1)
    for i, seed in enumerate((10, 11, 12)):
        alone = make_sim(task, 1, "pybullet")
        alone.reset(_rngs(seed))
        np.testing.assert_array_equal(np.stack([alone.step(a[i : i + 1]) for a in actions], axis=1)[0], joint[i])


@pytest.mark.parametrize("name", ["pendulum", "inverted_double_pendulum", "hopper"])
def test_state_round_trip_continues_the_trajectory_exactly(name):
    task = get_task(name)
    sim = make_sim(task, 2, "pybullet")
    sim.reset(_rngs(0, 1))
    for a in _random_actions(task, 4, (8, 2)):
        sim.step(a)
    state, obs = sim.get_state(), sim.observation()
    later = _random_actions(task, 5, (6, 2))
    expected = np.stack([sim.step(a) for a in later], axis=1)
    np.testing.assert_array_equal(sim.set_state(state), obs)
    np.testing.assert_array_equal(sim.get_state(), state)
    # Exact without contacts; with them PyBullet's hidden contact manifolds (warm start) are not part of the state,
    # which leaves differences of order 1e-11 (see the module docstring); 1e-8 bounds that.
    atol = 1e-8 if name == "hopper" else 0.0
    np.testing.assert_allclose(np.stack([sim.step(a) for a in later], axis=1), expected, rtol=0, atol=atol)
    # rollout from the same rows gives the same observations and leaves the copies alone
    before = sim.get_state()
    np.testing.assert_allclose(sim.rollout(state, later.transpose(1, 0, 2)), expected, rtol=0, atol=atol)
    np.testing.assert_array_equal(sim.get_state(), before)


def test_bad_actions_and_states_are_rejected_and_change_nothing():
    task = get_task("hopper")
    sim = make_sim(task, 2, "pybullet")
    sim.reset(_rngs(0, 1))
    state = sim.get_state()
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 3\)"):
        sim.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        sim.step(np.array([[0.0, np.nan, 0.0], [0.0, 0.0, 0.0]]))
    with pytest.raises(ValueError, match="states must have shape"):
        sim.set_state(state[:, :-1])
    with pytest.raises(ValueError, match="finite"):
        sim.rollout(np.full_like(state, np.inf), np.zeros((2, 1, 3)))
    with pytest.raises(ValueError, match="actions must have shape"):
        sim.rollout(state, np.zeros((2, 3)))
    np.testing.assert_array_equal(sim.get_state(), state)
    # out-of-box actions are clipped, as on MuJoCo
    clipped = sim.step(np.array([[5.0, -5.0, 0.5], [0.0, 2.0, -2.0]]))
    sim.set_state(state)
    np.testing.assert_array_equal(sim.step(np.array([[1.0, -1.0, 0.5], [0.0, 1.0, -1.0]])), clipped)
    with pytest.raises(ValueError, match="one generator per copy"):
        sim.reset(_rngs(0))


def test_building_and_stepping_is_silent(capfd):
    """PyBullet prints its build time and argv[0]= from C; none of it may reach the process's output."""
    sim = make_sim(get_task("reacher"), 2, "pybullet")
    sim.reset(_rngs(0, 1))
    sim.step(np.zeros((2, 2)))
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_flattened_file_has_no_includes_defaults_or_refs():
    text = flat_mjcf(get_task("hopper").model)
    for absent in ("<include", "<default", "class=", "ref=", "<light", "<actuator", "<sensor", "degree"):
        assert absent not in text


def test_missing_pybullet_says_how_to_install_and_mujoco_still_works(monkeypatch):
    monkeypatch.setitem(sys.modules, "pybullet", None)  # `import pybullet` now raises ImportError
    task = get_task("pendulum")
    with pytest.raises(ImportError) as info:
        make_sim(task, 1, "pybullet")
    assert 'pip install "mbrl-mujoco[pybullet]"' in str(info.value) == INSTALL_HINT
    assert np.isfinite(make_sim(task, 1, "mujoco").reset(_rngs(0))).all()


# ------------------------------------------------------------------------------------------ end to end on the CLI

_TINY_RUN = [
    "--env", "inverted_pendulum", "--profile", "quick", "--n-seeds", "2", "--no-progress",
    "--set", "episodes=2", "--set", "planner.n_sequences=30", "--set", "planner.horizon=5",
    "--set", "eval_horizon=5", "--threads", "1",
]  # fmt: skip


def _run(store, model: str, backend: str) -> None:
    from mbrl_mujoco.cli import main

    from mbrl_mujoco.profiles import uses_setting

    short = ["--set", "model.train.max_epochs=2"] if uses_setting(model, "model.train.max_epochs") else []
    assert main(["run", "--model", model, "--backend", backend, "--results", str(store), *_TINY_RUN, *short]) == 0


def _table_cells(store, capsys, *extra: str) -> list[dict]:
    import json

    from mbrl_mujoco.cli import main

    capsys.readouterr()
    assert main(["table", "--results", str(store), "--format", "json", *extra]) == 0
    return json.loads(capsys.readouterr().out)["cells"]


def test_run_on_pybullet_is_stored_apart_from_mujoco(tmp_path, capsys):
    """`run --backend pybullet` end to end (one model), beside the same cell on MuJoCo: the store keeps two runs
    and the table two cells, one per backend, and `--backend` selects one."""
    store = tmp_path / "results.db"
    _run(store, "det_nn", "pybullet")
    _run(store, "det_nn", "mujoco")
    cells = _table_cells(store, capsys)
    assert sorted(c["backend"] for c in cells) == ["mujoco", "pybullet"]
    assert {c["model"] for c in cells} == {"det_nn"} and all(c["count"] == 4 for c in cells)
    assert [c["backend"] for c in _table_cells(store, capsys, "--backend", "pybullet")] == ["pybullet"]


def test_run_on_pybullet_works_for_every_model(tmp_path, capsys):
    from mbrl_mujoco.models import MODEL_NAMES

    store = tmp_path / "results.db"
    for model in MODEL_NAMES:
        _run(store, model, "pybullet")
    cells = _table_cells(store, capsys, "--backend", "pybullet")
    assert sorted(c["model"] for c in cells) == sorted(MODEL_NAMES)
    assert all(np.isfinite(c["mean"]) and c["count"] == 4 for c in cells)


def test_run_without_pybullet_fails_with_the_install_command(monkeypatch, capsys):
    from mbrl_mujoco.cli import main

    monkeypatch.setitem(sys.modules, "pybullet", None)
    assert main(["run", "--model", "det_nn", "--backend", "pybullet", "--no-store", *_TINY_RUN]) == 1
    err = capsys.readouterr().err
    assert "run failed after 0 episodes" in err and 'pip install "mbrl-mujoco[pybullet]"' in err
