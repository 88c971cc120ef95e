"""Reacher, hopper and half cheetah against gymnasium's v5 environments: model constants, dynamics, resets, rewards."""

from __future__ import annotations

import math

import gymnasium
import mujoco
import numpy as np
import pytest
import torch

from mbrl_mujoco.tasks import get_task

GYM_IDS = {"reacher": "Reacher-v5", "hopper": "Hopper-v5", "half_cheetah": "HalfCheetah-v5"}
TASKS = tuple(GYM_IDS)
STEPS = 200
# Half cheetah is chaotic under random actions: a 1e-16 difference in the masses grows about tenfold every ten
# control steps, so a free-running comparison is only meaningful for its first ~50 steps (see HalfCheetah's notes).
FREE_RUN_STEPS = {"reacher": STEPS, "hopper": STEPS, "half_cheetah": 40}
# Reacher's fingertip - target entries: ours is the kinematics of the new state, Reacher-v5's the kinematics of
# RK4's last intermediate stage (see Reacher's notes); they are compared with the fresh kinematics of gymnasium's
# own state instead, and gymnasium's lag is only bounded.
REACHER_TIP = [8, 9]
REACHER_TIP_LAG = 1e-2


def gym_env(name: str):
    """Gymnasium's v5 environment for task `name`, unwrapped (no time limit) and never terminating."""
    options = {"terminate_when_unhealthy": False} if name == "hopper" else {}
    return gymnasium.make(GYM_IDS[name], **options).unwrapped


def observe(task, data: mujoco.MjData) -> np.ndarray:
    return task.observation(data.qpos, data.qvel, data.sensordata)


def fresh_reacher_tip(env) -> np.ndarray:
    """fingertip - target of gymnasium's reacher from its current qpos, with the kinematics recomputed."""
    data = mujoco.MjData(env.model)
    data.qpos[:] = env.data.qpos
    mujoco.mj_kinematics(env.model, data)
    return (data.body("fingertip").xpos - data.body("target").xpos)[:2]


def assert_obs_match(name: str, ours: np.ndarray, theirs: np.ndarray, env, *, rtol: float, step: int) -> None:
    if name == "reacher":
        fresh = fresh_reacher_tip(env)
        np.testing.assert_allclose(ours[REACHER_TIP], fresh, rtol=0, atol=1e-12, err_msg=f"step {step}")
        assert np.abs(ours[REACHER_TIP] - theirs[REACHER_TIP]).max() < REACHER_TIP_LAG
        keep = [i for i in range(len(ours)) if i not in REACHER_TIP]
        ours, theirs = ours[keep], theirs[keep]
    np.testing.assert_allclose(ours, theirs, rtol=rtol, atol=rtol * 1e-2, err_msg=f"step {step}")


# ---------------------------------------------------------------------------------------------------------------
# The physics: compiled constants and trajectories


MODEL_FIELDS = [
    # bodies and inertia
    "body_parentid", "body_pos", "body_quat", "body_mass", "body_inertia", "body_ipos", "body_iquat",
    # joints and dofs
    "jnt_type", "jnt_bodyid", "jnt_pos", "jnt_axis", "jnt_limited", "jnt_range", "jnt_stiffness", "jnt_solref",
    "jnt_solimp", "jnt_margin", "qpos0", "qpos_spring", "dof_bodyid", "dof_damping", "dof_armature",
    "dof_frictionloss",
    # geoms and contact
    "geom_type", "geom_bodyid", "geom_size", "geom_pos", "geom_quat", "geom_contype", "geom_conaffinity",
    "geom_condim", "geom_friction", "geom_solref", "geom_solimp", "geom_solmix", "geom_margin", "geom_gap",
    "geom_priority",
    # actuators
    "actuator_trntype", "actuator_trnid", "actuator_dyntype", "actuator_gaintype", "actuator_biastype",
    "actuator_gear", "actuator_gainprm", "actuator_biasprm", "actuator_ctrllimited", "actuator_ctrlrange",
    "actuator_forcelimited",
]  # fmt: skip
OPTION_FIELDS = [
    "timestep", "gravity", "integrator", "cone", "jacobian", "solver", "iterations", "tolerance", "ls_iterations",
    "ls_tolerance", "impratio", "noslip_iterations", "density", "viscosity", "wind", "o_margin", "disableflags",
    "enableflags",
]  # fmt: skip


@pytest.mark.parametrize("name", TASKS)
def test_model_constants_equal_gymnasium(name):
    ours, theirs = get_task(name).model, gym_env(name).model
    for size in ["nq", "nv", "nu", "nbody", "njnt", "ngeom", "neq", "ntendon"]:
        assert getattr(ours, size) == getattr(theirs, size), size
    for field in MODEL_FIELDS:
        # Rounding only: e.g. gymnasium's hopper spells 0.2 as 0.19999999999999996.
        np.testing.assert_allclose(getattr(ours, field), getattr(theirs, field), rtol=1e-14, atol=1e-15, err_msg=field)
    for field in OPTION_FIELDS:
        np.testing.assert_array_equal(getattr(ours.opt, field), getattr(theirs.opt, field), err_msg=f"opt.{field}")


def test_half_cheetah_weighs_14_kg():
    """gymnasium's settotalmass="14", which our model writes as a density."""
    assert get_task("half_cheetah").model.body_mass.sum() == pytest.approx(14.0, rel=1e-14)


@pytest.mark.parametrize("name", TASKS)
def test_task_constants_equal_gymnasium(name):
    task, env = get_task(name), gym_env(name)
    assert task.frame_skip == env.frame_skip
    assert task.dt == pytest.approx(env.dt, rel=1e-15)
    assert task.obs_dim == env.observation_space.shape[0]
    np.testing.assert_array_equal(task.act_low, env.action_space.low)
    np.testing.assert_array_equal(task.act_high, env.action_space.high)


@pytest.mark.parametrize("name", TASKS)
def test_free_run_matches_gymnasium(name):
    """Same start, same random actions, each simulation running on its own: the same observations."""
    task, env = get_task(name), gym_env(name)
    data = mujoco.MjData(task.model)
    theirs, _ = env.reset(seed=11)
    data.qpos[:], data.qvel[:] = env.data.qpos, env.data.qvel
    mujoco.mj_forward(task.model, data)
    assert_obs_match(name, observe(task, data), theirs, env, rtol=1e-12, step=0)

    actions = np.random.default_rng(12).uniform(task.act_low, task.act_high, size=(FREE_RUN_STEPS[name], task.act_dim))
    for t, action in enumerate(actions, start=1):
        theirs, *_ = env.step(action)
        data.ctrl[:] = action
        mujoco.mj_step(task.model, data, nstep=task.frame_skip)
        assert_obs_match(name, observe(task, data), theirs, env, rtol=1e-6, step=t)


@pytest.mark.parametrize("name", TASKS)
def test_stepwise_matches_gymnasium(name):
    """From each of gymnasium's states along a 200-step random trajectory (joints kicked to high speeds every 20
    steps),
    one control step of ours gives gymnasium's next observation. Copying the whole integration state, the solver's
    warm start included, makes this exact even where the free run diverges chaotically."""
    task, env = get_task(name), gym_env(name)
    data = mujoco.MjData(task.model)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(env.model, spec))
    rng = np.random.default_rng(21)
    env.reset(seed=22)
    # Kick the arm, or the legs (kicking the root would throw the robot off the ground).
    moving = np.arange(env.model.nv) < 2 if name == "reacher" else np.arange(env.model.nv) >= 3
    fastest, contacts = 0.0, 0
    for t in range(1, STEPS + 1):
        if t % 20 == 0:
            env.set_state(env.data.qpos.copy(), env.data.qvel + moving * rng.normal(0.0, 8.0, env.model.nv))
        mujoco.mj_getState(env.model, env.data, state, spec)
        mujoco.mj_setState(task.model, data, state, spec)
        action = rng.uniform(task.act_low, task.act_high)
        theirs, *_ = env.step(action)
        data.ctrl[:] = action
        mujoco.mj_step(task.model, data, nstep=task.frame_skip)
        assert_obs_match(name, observe(task, data), theirs, env, rtol=1e-9, step=t)
        fastest, contacts = max(fastest, np.abs(data.qvel).max()), contacts + (data.ncon > 0)
    assert fastest > 10.0  # the kicks reach hopper's velocity clip
    if name != "reacher":
        assert contacts > STEPS // 4, contacts  # the comparison covers ground contact, not only flight


def test_hopper_observation_clips_velocity_but_not_state():
    task = get_task("hopper")
    qpos, qvel = task.reset_state(np.random.default_rng(0))
    qvel[:] = [12.0, -30.0, 3.0, 10.0, -10.5, 0.0]
    obs = task.observation(qpos, qvel, np.zeros(0))
    np.testing.assert_array_equal(obs[5:], [10.0, -10.0, 3.0, 10.0, -10.0, 0.0])
    np.testing.assert_array_equal(obs[:5], qpos[1:])


def test_reacher_fingertip_kinematics_equal_mujoco():
    """Our planar kinematics of the fingertip and target equal MuJoCo's site positions for any qpos."""
    task = get_task("reacher")
    data = mujoco.MjData(task.model)
    qpos = np.random.default_rng(3).uniform(-4.0, 4.0, size=(50, task.model.nq))
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(task.model, data)
        np.testing.assert_allclose(task.fingertip_xy(q), data.site("fingertip").xpos[:2], rtol=0, atol=1e-15)
        np.testing.assert_allclose(task.target_xy(q), data.site("target").xpos[:2], rtol=0, atol=1e-15)
        assert data.site("fingertip").xpos[2] == pytest.approx(data.site("target").xpos[2])  # planar


@pytest.mark.parametrize("name", TASKS)
def test_observation_batched_over_leading_dims(name):
    task = get_task(name)
    rng = np.random.default_rng(4)
    qpos = rng.normal(size=(4, 7, task.model.nq))
    qvel = rng.normal(scale=8.0, size=(4, 7, task.model.nv))
    sensordata = np.zeros((4, 7, task.model.nsensordata))
    batched = task.observation(qpos, qvel, sensordata)
    assert batched.shape == (4, 7, task.obs_dim)
    for i, j in np.ndindex(4, 7):
        np.testing.assert_array_equal(batched[i, j], task.observation(qpos[i, j], qvel[i, j], sensordata[i, j]))


def test_observation_layouts():
    """Named indices where DESIGN §3 and gymnasium's documentation put them."""
    reacher, hopper, cheetah = (get_task(n) for n in TASKS)
    assert (reacher.obs.target_x, reacher.obs.shoulder_dot, reacher.obs.tip_dx, reacher.obs.tip_dy) == (4, 6, 8, 9)
    assert (hopper.obs.height, hopper.obs.vx, hopper.obs_dim) == (0, 5, 11)
    assert (cheetah.obs.z, cheetah.obs.vx, cheetah.obs.ffoot_dot, cheetah.obs_dim) == (0, 8, 16, 17)
    assert [len(t.obs_names) for t in (reacher, hopper, cheetah)] == [10, 11, 17]
    assert [(t.horizon, t.episodes) for t in (reacher, hopper, cheetah)] == [(50, 50), (500, 100), (500, 100)]
    assert [t.gym_id for t in (reacher, hopper, cheetah)] == [
        "mbrl_mujoco/Reacher-v0", "mbrl_mujoco/Hopper-v0", "mbrl_mujoco/HalfCheetah-v0",
    ]  # fmt: skip


# ---------------------------------------------------------------------------------------------------------------
# Resets


@pytest.mark.parametrize("name", TASKS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reset_equals_gymnasium_for_the_same_seed(name, seed):
    """Drawn in gymnasium's order from the same generator, our reset is gymnasium's reset, bit for bit."""
    task, env = get_task(name), gym_env(name)
    env.reset(seed=seed)
    qpos, qvel = task.reset_state(np.random.default_rng(seed))
    np.testing.assert_array_equal(qpos, env.data.qpos)
    np.testing.assert_array_equal(qvel, env.data.qvel)


def draws(name: str, n: int = 2000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    task = get_task(name)
    rng = np.random.default_rng(seed)
    qpos, qvel = zip(*(task.reset_state(rng) for _ in range(n)))
    return np.array(qpos), np.array(qvel)


@pytest.mark.parametrize("name", TASKS)
def test_reset_shapes_and_seed_determinism(name):
    task = get_task(name)
    qpos, qvel = task.reset_state(np.random.default_rng(5))
    assert qpos.shape == (task.model.nq,) and qvel.shape == (task.model.nv,)
    again = task.reset_state(np.random.default_rng(5))
    other = task.reset_state(np.random.default_rng(6))
    np.testing.assert_array_equal(qpos, again[0])
    np.testing.assert_array_equal(qvel, again[1])
    assert not np.array_equal(qpos, other[0])


def test_reacher_reset_distribution():
    qpos, qvel = draws("reacher")
    arm, target = qpos[:, :2], qpos[:, 2:]
    assert np.abs(arm).max() <= 0.1 and np.abs(arm).max() > 0.099  # U(-0.1, 0.1) about qpos0 = 0
    assert np.abs(qvel[:, :2]).max() <= 0.005 and np.abs(qvel[:, :2]).max() > 0.00499
    np.testing.assert_array_equal(qvel[:, 2:], 0.0)
    radius = np.hypot(target[:, 0], target[:, 1])
    assert radius.max() < 0.2 and radius.max() > 0.199
    # Uniform in the disc: P(r < 0.1) = 1/4 and the direction uniform; 2000 draws give a standard error of ~0.01.
    assert abs((radius < 0.1).mean() - 0.25) < 0.05
    assert abs((target[:, 0] > 0).mean() - 0.5) < 0.05 and abs((target[:, 1] > 0).mean() - 0.5) < 0.05


def test_hopper_reset_distribution():
    task = get_task("hopper")
    qpos, qvel = draws("hopper")
    noise = qpos - task.model.qpos0
    assert task.model.qpos0[1] == 1.25  # rootz starts at its reference, the standing height
    for x in (noise, qvel):
        assert np.abs(x).max() <= 5e-3 and np.abs(x).max() > 4.99e-3
        assert abs(x.std() - 5e-3 / math.sqrt(3)) < 1e-4  # uniform's standard deviation


def test_half_cheetah_reset_distribution():
    task = get_task("half_cheetah")
    qpos, qvel = draws("half_cheetah")
    noise = qpos - task.model.qpos0
    assert np.abs(noise).max() <= 0.1 and np.abs(noise).max() > 0.0999
    assert abs(qvel.std() - 0.1) < 0.003 and abs(qvel.mean()) < 0.003  # 0.1 N(0, 1), 18000 numbers
    assert np.abs(qvel).max() > 0.3  # Gaussian tails, not a uniform box


# ---------------------------------------------------------------------------------------------------------------
# Rewards: the paper's Table 3, against a scalar implementation in plain python


def paper_reward(name: str, obs: list[float], act: list[float], height_ref: float = 1.25) -> float:
    """The paper's reward for one observation, the indices written out as gymnasium documents them."""
    if name == "reacher":
        return -math.sqrt(obs[8] ** 2 + obs[9] ** 2) - sum(a * a for a in act)
    if name == "hopper":
        return obs[5] - 0.1 * sum(a * a for a in act) - 3.0 * (obs[0] - height_ref) ** 2 + 1.0
    if name == "half_cheetah":
        return obs[8] - 0.1 * sum(a * a for a in act)
    raise AssertionError(name)


CASES = [("reacher", {}, 1.25), ("half_cheetah", {}, 1.25)] + [
    ("hopper", options, ref)
    for options, ref in [({}, 1.25), ({"height_mode": "relative"}, 1.25), ({"height_mode": "mbbl"}, 1.3),
                         ({"height_mode": "literal"}, 0.0)]
]  # fmt: skip


@pytest.mark.parametrize(("name", "options", "height_ref"), CASES)
def test_reward_equals_scalar_formula(name, options, height_ref):
    task = get_task(name, **options)
    gen = torch.Generator().manual_seed(7)
    obs = torch.randn(4, 7, task.obs_dim, generator=gen, dtype=torch.float64) + 1.0
    act = torch.rand(4, 7, task.act_dim, generator=gen, dtype=torch.float64) * 2 - 1
    reward = task.reward(obs, act)
    assert reward.shape == (4, 7)
    for i, j in np.ndindex(4, 7):
        expected = paper_reward(name, obs[i, j].tolist(), act[i, j].tolist(), height_ref)
        assert reward[i, j].item() == pytest.approx(expected, rel=1e-12, abs=1e-12)

    terms = task.reward_terms(obs, act)
    assert all(term.shape == (4, 7) for term in terms.values())
    torch.testing.assert_close(sum(terms.values()), reward, rtol=0, atol=0)


@pytest.mark.parametrize("name", TASKS)
def test_reward_keeps_dtype_and_gradient(name):
    task = get_task(name)
    obs = torch.randn(3, task.obs_dim, dtype=torch.float32, requires_grad=True)
    act = torch.rand(3, task.act_dim, dtype=torch.float32)
    reward = task.reward(obs, act)
    assert reward.dtype == torch.float32 and reward.shape == (3,)
    reward.sum().backward()
    assert torch.isfinite(obs.grad).all()


def test_hopper_standing_costs_nothing_but_literal_height_punishes_it():
    """Standing still: h = 0 in the default variant; the literal reading costs 3·1.25² per step."""
    obs = torch.zeros(11, dtype=torch.float64)
    obs[0] = 1.25
    zero = torch.zeros(3, dtype=torch.float64)
    terms = {mode: get_task("hopper", height_mode=mode).reward_terms(obs, zero)["height"].item()
             for mode in ("relative", "mbbl", "literal")}  # fmt: skip
    assert terms == pytest.approx({"relative": 0.0, "mbbl": -3 * 0.05**2, "literal": -3 * 1.25**2})


def test_hopper_unknown_height_mode_names_the_valid_ones():
    with pytest.raises(ValueError, match="height_mode.*relative, mbbl, literal"):
        get_task("hopper", height_mode="absolute")
    assert get_task("hopper", height_mode="mbbl").reward_formula.endswith("h = z - 1.3")
