"""The paper's hopper and half cheetah (pybullet-gym's HopperMuJoCoEnv-v0 and HalfCheetahMuJoCoEnv-v0 on PyBullet),
rebuilt on MuJoCo: every parameter against what PyBullet made of pybullet-gym's files, and short dynamics checks
against PyBullet loading our files the way pybullet-gym loaded its own.

The PyBullet numbers below were measured on PyBullet 3.2.7 running pybullet-gym's own classes and MJCF files
(benelot/pybullet-gym at bc68201, `pybulletgym/envs/assets/mjcf/{hopper,half_cheetah}.xml`): `getDynamicsInfo`
(masses, local inertia diagonals, inertial positions), `getJointInfo` (limits, damping) and stepping. The tests that
run PyBullet load OUR files with pybullet-gym's loading (its flags, scene parameters, motor switch-off and torque
control); PyBullet then computes from our file the masses and inertias it computed from pybullet-gym's.
"""

from __future__ import annotations

import math
from importlib import resources

import mujoco
import numpy as np
import pytest
import torch

from mbrl_mujoco.sim import make_sim
from mbrl_mujoco.tasks import get_task, task_class, task_variants
from mbrl_mujoco.tasks.walker_paper import CONTACTS

TASKS = ("hopper", "half_cheetah")

# Measured in PyBullet on pybullet-gym's files (getDynamicsInfo): mass, local inertia diagonal, inertial position in
# the body's frame (the body frames of our files: each at its hinge; PyBullet's hopper frames are global, so its
# centres of mass were measured as world positions 1.25, 0.825, 0.35 and (0.065, 0, 0.1) at the loaded pose).
PYBULLET_BODIES = {
    "hopper": {
        "torso": (3.665192295235619, (0.11264361102090639, 0.11264361102090639, 0.019792038721966075), (0, 0, 1.25)),
        "thigh": (4.057890077863049, (0.14517098787635424, 0.14517098787635424, 0.021912606783264114), (0, 0, -0.225)),
        "leg": (2.781356678001823, (0.10689681448332983, 0.10689681448332983, 0.011867121560890273), (0, 0, -0.25)),
        "foot": (5.3155743502388155, (0.03543716138442669, 0.17191452442281518, 0.17191452442281518), (0.065, 0, 0)),
    },
    "half_cheetah": {
        "torso": (9.45733335583469, (0.11850954790425451, 1.5646349198758465, 1.4927563304017173), (0, 0, 0)),
        "bthigh": (2.3355269537212036, (0.026652967211981606, 0.043289211762144474, 0.019930894585686074), (0, 0, 0)),
        "bshin": (2.4020031892472424, (0.014834623910841841, 0.043925331488187634, 0.032479133422815595), (0, 0, 0)),
        "bfoot": (10.0, (0.07927708076065788, 0.09446023602144789, 0.029289821982292942), (0, 0, 0)),
        "fthigh": (2.1759843846871485, (0.024566760558901394, 0.035076196006900914, 0.013579024098597145), (0, 0, 0)),
        "fshin": (1.8170134062463057, (0.015169275220180781, 0.023169122181025216, 0.010563047215886386), (0, 0, 0)),
        "ffoot": (10.0, (0.05643309656387259, 0.08506240486834088, 0.04273597502597122), (0, 0, 0)),
    },
}
# Measured getJointInfo lower/upper limits (the hopper's degrees converted by PyBullet's loader); root joints unlimited.
PYBULLET_LIMITS = {
    "hopper": {"thigh": (-150, 0), "leg": (-150, 0), "foot": (-45, 45)},  # degrees
    "half_cheetah": {"bthigh": (-0.52, 1.05), "bshin": (-0.785, 0.785), "bfoot": (-0.4, 0.785),
                     "fthigh": (-1.5, 0.8), "fshin": (-1.2, 1.1), "ffoot": (-3.1, -0.3)},  # radians
}
# pybullet-gym's torque per unit of action: power × power_coef (walker_base.py:29; hopper power 0.75 × the default
# power_coef 100, robot_bases.py:95; cheetah power 1 × half_cheetah.py:49-54). Measured by spying on the torques sent.
TORQUE_PER_UNIT = {"hopper": (75.0, 75.0, 75.0), "half_cheetah": (120.0, 90.0, 60.0, 140.0, 60.0, 30.0)}
JOINTS = {
    "hopper": ("rootx", "rootz", "rooty", "thigh", "leg", "foot"),
    "half_cheetah": ("rootx", "rootz", "rooty", "bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"),
}


def paper(name: str, **options):
    return get_task(name, "paper", **options)


def fresh_model(task) -> mujoco.MjModel:
    """A private copy of the task's model, to change (the task's own is shared)."""
    return mujoco.MjModel.from_xml_path(str(resources.files("mbrl_mujoco.tasks") / task.xml_file))


# ---------------------------------------------------------------------------------------------------------------
# Registration and constants


@pytest.mark.parametrize("name", TASKS)
def test_registered_as_the_paper_variant(name):
    cls = task_class(name, "paper")
    assert "paper" in task_variants(name) and cls.variant == "paper" and cls.name == name
    assert cls.gym_id == {"hopper": "mbrl_mujoco/HopperPaper-v0", "half_cheetah": "mbrl_mujoco/HalfCheetahPaper-v0"}[name]
    assert (cls.horizon, cls.episodes) == (500, 100)  # the paper's Table 2, as the gymnasium variants


@pytest.mark.parametrize("name", TASKS)
def test_control_period_gravity_and_integrator(name):
    """StadiumScene(gravity=9.8, timestep=0.0165/4, frame_skip=4) (walker_base_env.py:17): one stepSimulation of
    0.0165 s in 4 substeps; semi-implicit Euler."""
    task = paper(name)
    m = task.model
    assert m.opt.timestep == 0.0165 / 4 and task.frame_skip == 4
    assert task.dt == pytest.approx(0.0165, rel=1e-15)
    np.testing.assert_array_equal(m.opt.gravity, [0, 0, -9.8])
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert m.opt.density == 0 and m.opt.viscosity == 0


@pytest.mark.parametrize("name", TASKS)
def test_action_is_power_times_coef_times_clipped_action(name):
    task = paper(name)
    m, d = task.model, mujoco.MjData(task.model)
    np.testing.assert_array_equal(task.act_low, -1.0)
    np.testing.assert_array_equal(task.act_high, 1.0)
    coef = np.array(TORQUE_PER_UNIT[name])
    dofs = [int(m.joint(j).dofadr[0]) for j in JOINTS[name][3:]]
    for a in (np.linspace(-0.9, 0.9, task.act_dim), np.linspace(-3, 3, task.act_dim), np.full(task.act_dim, 1.7)):
        d.ctrl[:] = a
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.qfrc_actuator[dofs], coef * np.clip(a, -1, 1), rtol=1e-15)
        assert np.all(np.delete(d.qfrc_actuator, dofs) == 0)  # the root joints are not driven


@pytest.mark.parametrize("name", TASKS)
def test_joint_limits_and_no_damping_armature_or_springs(name):
    """PyBullet's loader reads ranges (limited from the attribute or <default>), and nothing of damping, armature or
    stiffness (getJointInfo damping 0; BulletMJCFImporter parses none of them)."""
    m = paper(name).model
    for j in JOINTS[name][:3]:
        assert not m.jnt_limited[m.joint(j).id], j
    for j, (lo, hi) in PYBULLET_LIMITS[name].items():
        scale = math.pi / 180 if name == "hopper" else 1.0
        assert m.jnt_limited[m.joint(j).id], j
        np.testing.assert_allclose(m.jnt_range[m.joint(j).id], [lo * scale, hi * scale], rtol=1e-15, err_msg=j)
    assert not m.dof_damping.any() and not m.dof_armature.any() and not m.jnt_stiffness.any()
    assert not m.dof_frictionloss.any()
    np.testing.assert_array_equal(m.qpos0, 0)  # no ref: PyBullet's joints read 0 where the file puts the bodies


@pytest.mark.parametrize("name", TASKS)
def test_masses_inertias_and_centres_of_mass_are_pybullets(name):
    m = paper(name).model
    for body, (mass, inertia, ipos) in PYBULLET_BODIES[name].items():
        b = m.body(body).id
        assert m.body_mass[b] == pytest.approx(mass, rel=1e-14), body
        np.testing.assert_allclose(m.body_inertia[b], inertia, rtol=1e-14, err_msg=body)
        np.testing.assert_allclose(m.body_ipos[b], ipos, atol=1e-15, err_msg=body)
        np.testing.assert_allclose(m.body_iquat[b], [1, 0, 0, 0], atol=1e-15, err_msg=body)  # principal axes = body axes
    total = {"hopper": 15.820013401339306, "half_cheetah": 38.18786128973659}[name]
    assert m.body_mass.sum() == pytest.approx(total, rel=1e-14)  # the cheetah: not gymnasium's 14 kg


@pytest.mark.parametrize("name", TASKS)
def test_friction_and_contacts(name):
    """0.64 = 0.8 (the links, pybullet-gym's MJCF) × 0.8 (the stadium floor, scenes/stadium.py:33), which Bullet
    multiplies; the cheetah's rolling and spinning 0.08 = 0.1 (floor, from its second reset) × 0.8."""
    m = paper(name).model
    friction = [0.64, 0, 0] if name == "hopper" else [0.64, 0.08, 0.08]
    np.testing.assert_allclose(m.geom_friction, np.tile(friction, (m.ngeom, 1)), rtol=1e-15)
    assert set(m.geom_condim) == {3 if name == "hopper" else 6}
    assert not m.geom_priority.any()


@pytest.mark.parametrize("name", TASKS)
def test_no_self_collision_only_floor_contacts(name):
    """PyBullet: URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS on the hopper's chain, conaffinity 0 on the cheetah; no
    two links ever touch (measured with overlapping links). Folded poses: only floor contacts here too."""
    task = paper(name)
    m, d = task.model, mujoco.MjData(task.model)
    floor = m.geom("floor").id
    folded = {"hopper": [0, 0.3, 0, -2.6, -2.6, 0.78], "half_cheetah": [0, 0.2, 0, 1.05, 0.785, 0.785, -1.5, 1.1, -3.1]}
    d.qpos[:] = folded[name]
    mujoco.mj_forward(m, d)
    for c in d.contact[: d.ncon]:
        assert floor in (c.geom1, c.geom2), (m.geom(c.geom1).name, m.geom(c.geom2).name)


# ---------------------------------------------------------------------------------------------------------------
# Reset, observation, reward


@pytest.mark.parametrize("name", TASKS)
def test_reset_every_joint_uniform_and_still(name):
    """WalkerBase.robot_specific_reset (walker_base.py:14-17): every ordered joint, root joints included,
    U(-0.1, 0.1), velocity 0; one uniform draw of nq numbers here."""
    task = paper(name)
    m = task.model
    qpos, qvel = task.reset_state(np.random.default_rng(3))
    np.testing.assert_array_equal(qpos, np.random.default_rng(3).uniform(-0.1, 0.1, m.nq))
    np.testing.assert_array_equal(qvel, np.zeros(m.nv))
    draws = np.array([task.reset_state(np.random.default_rng(s))[0] for s in range(400)])
    assert draws.min() >= -0.1 and draws.max() < 0.1
    assert (draws.min(0) < -0.095).all() and (draws.max(0) > 0.095).all()  # every joint spans the range
    assert abs(draws.mean()) < 0.01


@pytest.mark.parametrize("name", TASKS)
def test_observation_is_qpos_without_rootx_then_qvel(name):
    """calc_state (hopper.py:18-25, half_cheetah.py:18-25): positions of the ordered joints [1:], then the
    velocities of all of them, clipped to ±10 for the hopper only."""
    task = paper(name)
    m = task.model
    rng = np.random.default_rng(5)
    qpos, qvel = rng.uniform(-1, 1, m.nq), rng.uniform(-25, 25, m.nv)
    obs = task.observation(qpos, qvel, np.zeros(0))
    joints = JOINTS[name]
    assert obs.shape == (2 * len(joints) - 1,) == (task.obs_dim,)
    for i, j in enumerate(joints[1:]):
        assert obs[i] == qpos[m.joint(j).qposadr[0]], j
    for i, j in enumerate(joints):
        v = qvel[m.joint(j).dofadr[0]]
        expected = np.clip(v, -10, 10) if name == "hopper" else v
        assert obs[len(joints) - 1 + i] == expected, j
    if name == "hopper":
        assert np.abs(obs[5:]).max() == 10.0 and np.abs(qvel).max() > 10  # clipped, the state is not
    assert task.obs.vx == len(joints) - 1
    batched = task.observation(np.tile(qpos, (2, 3, 1)), np.tile(qvel, (2, 3, 1)), np.zeros((2, 3, 0)))
    np.testing.assert_array_equal(batched, np.broadcast_to(obs, (2, 3, task.obs_dim)))


@pytest.mark.parametrize("name", TASKS)
def test_reward_terms_sum_to_the_papers_formula(name):
    task = paper(name)
    obs = torch.randn(7, task.obs_dim, dtype=torch.float64)
    act = torch.rand(7, task.act_dim, dtype=torch.float64) * 2 - 1
    terms = task.reward_terms(obs, act)
    torch.testing.assert_close(task.reward(obs, act), sum(terms.values()), rtol=0, atol=0)
    ctrl = -0.1 * (act**2).sum(-1)
    if name == "hopper":
        assert set(terms) == {"forward", "ctrl", "height", "alive"}
        expected = obs[:, 5] + ctrl - 3 * obs[:, 0] ** 2 + 1  # ẋ = observation 5, h = observation 0
    else:
        assert set(terms) == {"forward", "ctrl"}
        expected = obs[:, 8] + ctrl  # ẋ = observation 8
    torch.testing.assert_close(task.reward(obs, act), expected, rtol=1e-15, atol=1e-15)


@pytest.mark.parametrize("contacts", CONTACTS)
def test_hopper_standing_reads_minus_four_centimetres_and_costs_almost_nothing(contacts):
    """Dropped from the loaded pose with zero action, observation 0 settles at -0.040 before the hopper tips over
    (PyBullet, measured on pybullet-gym's hopper: -0.0399 to -0.0400 on steps 11-16); the `erp` contacts, stiff
    but not damped past the inelastic, wobble 1 mm on the way."""
    task = paper("hopper", contacts=contacts)
    m, d = task.model, mujoco.MjData(task.model)
    heights = []
    for _ in range(17):
        mujoco.mj_step(m, d, task.frame_skip)
        heights.append(task.observation(d.qpos, d.qvel, d.sensordata)[0])
    np.testing.assert_allclose(heights[10:], -0.040, atol=1.5e-3 if contacts == "erp" else 5e-4)
    np.testing.assert_allclose(heights[12:], -0.040, atol=5e-4)
    obs = torch.zeros(task.obs_dim, dtype=torch.float64)
    obs[0] = heights[-1]
    assert float(task.reward_terms(obs, torch.zeros(3))["height"]) == pytest.approx(-3 * 0.04**2, rel=0.03)


# ---------------------------------------------------------------------------------------------------------------
# The batched simulator


@pytest.mark.parametrize("name", TASKS)
def test_make_sim_steps_and_rollout_equals_stepping(name):
    task = paper(name)
    sim = make_sim(task, 2)
    obs = sim.reset([np.random.default_rng(0), np.random.default_rng(1)])
    assert obs.shape == (2, task.obs_dim) and np.isfinite(obs).all()
    state = sim.get_state()
    actions = np.random.default_rng(2).uniform(-1, 1, (2, 8, task.act_dim))
    rolled = sim.rollout(state, actions)
    stepped = np.stack([sim.step(actions[:, t]) for t in range(8)], axis=1)
    np.testing.assert_allclose(rolled, stepped, rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------------------------------------------------------
# Against PyBullet, loading our files the way pybullet-gym loaded its own


pb = pytest.importorskip("pybullet", reason="the PyBullet comparison needs pybullet")


class PybulletGymWorld:
    """Our MJCF on PyBullet as pybullet-gym ran its own: World.clean_everything (gravity 9.8, contact ERP 0.9,
    fixedTimeStep 0.0165 in 4 substeps, 5 solver iterations; roboschool/scenes/scene_bases.py:70-73), loadMJCF
    with URDF_USE_SELF_COLLISION | ..._EXCLUDE_ALL_PARENTS (robot_bases.py:123), the links' friction 0.8 (pybullet-gym's
    MJCF) and the floor's 0.8 and restitution 0.5 (scenes/stadium.py:33; the cheetah's floor also spinning and rolling
    0.1, half_cheetah.py:47 from the second reset), every joint motor off (robot_bases.py:62), a torque per actuated
    joint (robot_bases.py:365). Bullet's link damping is pybullet-gym's default (0.04) unless `link_damping=False`."""

    def __init__(self, task, *, link_damping: bool = True):
        from mbrl_mujoco.sim.pybullet_sim import _quiet_fds

        self.task = task
        with _quiet_fds():
            self.cid = pb.connect(pb.DIRECT)
        kw = {"physicsClientId": self.cid}
        pb.setGravity(0, 0, -9.8, **kw)
        pb.setDefaultContactERP(0.9, **kw)
        pb.setPhysicsEngineParameter(fixedTimeStep=0.0165, numSolverIterations=5, numSubSteps=4, **kw)
        path = str(resources.files("mbrl_mujoco.tasks") / task.xml_file)
        flags = pb.URDF_USE_SELF_COLLISION | pb.URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS
        with _quiet_fds():
            bodies = pb.loadMJCF(path, flags=flags, **kw)
        (self.robot,) = [b for b in bodies if pb.getNumJoints(b, **kw)]
        (floor,) = [b for b in bodies if b != self.robot]
        extra = {"spinningFriction": 0.1, "rollingFriction": 0.1} if task.name == "half_cheetah" else {}
        pb.changeDynamics(floor, -1, lateralFriction=0.8, restitution=0.5, **extra, **kw)
        n = pb.getNumJoints(self.robot, **kw)
        self.joints = [j for j in range(n) if pb.getJointInfo(self.robot, j, **kw)[2] != pb.JOINT_FIXED]
        names = [pb.getJointInfo(self.robot, j, **kw)[1].decode() for j in self.joints]
        assert tuple(names) == JOINTS[task.name]
        for j in range(n):
            pb.changeDynamics(self.robot, j, lateralFriction=0.8, **kw)
            pb.setJointMotorControl2(self.robot, j, pb.POSITION_CONTROL, positionGain=0.1, velocityGain=0.1, force=0, **kw)
        if not link_damping:
            pb.changeDynamics(self.robot, -1, linearDamping=0, angularDamping=0, **kw)
        self.kw = kw

    def dynamics(self, link: int):
        return pb.getDynamicsInfo(self.robot, link, **self.kw)

    def run(self, qpos: np.ndarray, actions: np.ndarray, qvel: np.ndarray | None = None) -> np.ndarray:
        """Observations after each control step from (qpos, qvel) under `actions`."""
        qvel = np.zeros(len(qpos)) if qvel is None else qvel
        for j, q, v in zip(self.joints, qpos, qvel):
            pb.resetJointState(self.robot, j, float(q), float(v), **self.kw)
        coef = TORQUE_PER_UNIT[self.task.name]
        out = []
        for a in actions:
            for j, c, u in zip(self.joints[3:], coef, np.clip(a, -1, 1)):
                pb.setJointMotorControl2(self.robot, j, pb.TORQUE_CONTROL, force=c * float(u), **self.kw)
            pb.stepSimulation(**self.kw)
            states = pb.getJointStates(self.robot, self.joints, **self.kw)
            q, v = np.array([s[0] for s in states]), np.array([s[1] for s in states])
            out.append(self.task.observation(q, v, np.zeros(0)))
        return np.array(out)

    def close(self):
        pb.disconnect(**self.kw)


def mujoco_run(task, qpos: np.ndarray, actions: np.ndarray, qvel: np.ndarray | None = None) -> np.ndarray:
    m, d = task.model, mujoco.MjData(task.model)
    d.qpos[:] = qpos
    d.qvel[:] = 0 if qvel is None else qvel
    out = []
    for a in actions:
        d.ctrl[:] = a
        mujoco.mj_step(m, d, task.frame_skip)
        out.append(task.observation(d.qpos, d.qvel, d.sensordata))
    return np.array(out)


@pytest.fixture
def world(request):
    worlds = []

    def make(task, **kw):
        worlds.append(PybulletGymWorld(task, **kw))
        return worlds[-1]

    yield make
    for w in worlds:
        w.close()


@pytest.mark.parametrize("name", TASKS)
def test_pybullet_computes_from_our_file_the_masses_inertias_and_limits_it_computed_from_pybullet_gyms(name, world):
    """PyBullet's own loader on our file: its masses, box inertias and joint limits equal our compiled model's (and
    so the numbers measured on pybullet-gym's file); joint damping 0."""
    task = paper(name)
    m, w = task.model, world(task)
    links = {pb.getJointInfo(w.robot, j, **w.kw)[12].decode(): j for j in range(pb.getNumJoints(w.robot, **w.kw))}
    for body in PYBULLET_BODIES[name]:
        info = w.dynamics(links[body])
        assert info[0] == pytest.approx(m.body_mass[m.body(body).id], rel=1e-12), body
        np.testing.assert_allclose(info[2], m.body_inertia[m.body(body).id], rtol=1e-6, err_msg=body)  # float32 file
        np.testing.assert_allclose(info[3], m.body_ipos[m.body(body).id], atol=1e-7, err_msg=body)
    for j, name_ in zip(w.joints, JOINTS[name]):
        info = pb.getJointInfo(w.robot, j, **w.kw)
        assert info[6] == 0.0  # no joint damping
        jid = m.joint(name_).id
        if m.jnt_limited[jid]:
            np.testing.assert_allclose(info[8:10], m.jnt_range[jid], rtol=1e-6, atol=1e-7, err_msg=name_)
        else:
            assert info[8] > info[9], name_  # PyBullet's mark of an unlimited joint


FREE_FLIGHT = {  # high above the floor, every joint well inside its range
    "hopper": [0.0, 1.0, 0.05, -1.0, -1.0, 0.1],
    "half_cheetah": [0.0, 1.0, 0.05, 0.2, 0.0, 0.2, -0.3, 0.0, -1.5],
}


@pytest.mark.parametrize("name", TASKS)
def test_free_flight_equals_pybullet(name, world):
    """No contact and no limit: the same masses, inertias, frames, torques, gravity, timestep and integrator give
    PyBullet's trajectory to float32 parsing (Bullet's link damping off here; see the next test)."""
    task = paper(name)
    actions = 0.1 * np.random.default_rng(1).uniform(-1, 1, (12, task.act_dim))
    ours = mujoco_run(task, np.array(FREE_FLIGHT[name]), actions)
    theirs = world(task, link_damping=False).run(np.array(FREE_FLIGHT[name]), actions)
    m = task.model
    for j, (lo, hi) in PYBULLET_LIMITS[name].items():  # the premise: no limit was reached
        scale = math.pi / 180 if name == "hopper" else 1.0
        q = ours[:, JOINTS[name].index(j) - 1]
        assert (q > lo * scale + 0.05).all() and (q < hi * scale - 0.05).all(), j
    assert ours[:, 0].min() > 0.5  # the premise: no contact
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=2e-6)
    assert np.abs(ours[:, m.nq - 1 :]).max() > 0.5  # it did move


@pytest.mark.parametrize("name", TASKS)
def test_bullets_link_damping_is_the_one_free_flight_difference(name, world):
    """Not reproduced: pybullet-gym leaves Bullet's default link damping on, -0.04·m·(1 + |v|)·v on each link
    (btMultiBody.cpp). In free translation at 1 m/s it costs PyBullet 0.13 % of the speed a step; MuJoCo none."""
    task = paper(name)
    qvel = np.zeros(task.model.nv)
    qvel[0] = 1.0
    actions = np.zeros((10, task.act_dim))
    start = np.array(FREE_FLIGHT[name])
    w = world(task)
    pb.setGravity(0, 0, 0, **w.kw)
    theirs = w.run(start, actions, qvel)
    vx = task.obs.vx
    per_step = theirs[1:, vx] / theirs[:-1, vx]
    np.testing.assert_allclose(per_step, math.exp(-0.04 * 2 * 0.0165), rtol=5e-5)  # k (1 + |v|), v ≈ 1
    m = fresh_model(task)
    m.opt.gravity[:] = 0
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = start, qvel
    mujoco.mj_step(m, d, 10 * task.frame_skip)
    assert d.qvel[0] == pytest.approx(1.0, abs=1e-12)


def test_hopper_standing_height_equals_pybullets(world):
    task = paper("hopper")
    start, actions = np.zeros(6), np.zeros((17, 3))
    theirs = world(task).run(start, actions)[11:, 0]
    ours = mujoco_run(task, start, actions)[11:, 0]
    np.testing.assert_allclose(theirs, -0.040, atol=5e-4)
    np.testing.assert_allclose(ours, theirs, atol=1e-3)  # the erp contacts' 1 mm wobble on landing (step 12)
    np.testing.assert_allclose(ours[1:], theirs[1:], atol=5e-4)


def test_a_joint_driven_into_its_limit_stops_and_recovers_like_pybullets(world):
    """The thigh driven into its upper limit 0 with 75 N·m in free flight: Bullet overshoots 0.023 rad and its ERP
    takes 0.59 of the excess back every control step; the stiff MuJoCo limit (damping ratio 1.2) follows."""
    task = paper("hopper")
    start = np.array([0, 1.0, 0, -0.3, -1.0, 0])
    actions = np.tile([1.0, 0.0, 0.0], (8, 1))
    w = world(task, link_damping=False)
    pb.setGravity(0, 0, 0, **w.kw)
    theirs = w.run(start, actions)[:, 2]
    m = fresh_model(task)
    m.opt.gravity[:] = 0
    d = mujoco.MjData(m)
    d.qpos[:] = start
    ours = []
    for a in actions:
        d.ctrl[:] = a
        mujoco.mj_step(m, d, task.frame_skip)
        ours.append(d.qpos[m.joint("thigh").qposadr[0]])
    assert theirs[1] > 0.01 and theirs[-1] < 1e-3  # Bullet: overshoot, then back to the limit
    np.testing.assert_allclose(ours, theirs, atol=4e-3)


def test_an_unknown_contact_law_is_refused_with_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown contacts 'soft'; valid: erp, stiff"):
        paper("hopper", contacts="soft")


@pytest.mark.parametrize("name", TASKS)
def test_erp_contacts_throw_a_foot_reset_inside_the_floor_out_and_stiff_ones_less(name):
    """A foot 3 cm inside the floor, zero action: the `erp` law (the default) throws the root up faster than the
    earlier `stiff` one, as Bullet's contact ERP 0.9 does (benchmarks/walkers_world.py has the distributions)."""
    speeds = {}
    for contacts in CONTACTS:
        task = paper(name, contacts=contacts)
        m, d = task.model, mujoco.MjData(task.model)
        z = m.joint("rootz").qposadr[0]
        while max((-d.contact[i].dist for i in range(d.ncon)), default=0.0) < 0.03:  # lower it 3 cm into the floor
            d.qpos[z] -= 0.001
            mujoco.mj_forward(m, d)
        peak = 0.0
        for _ in range(3):
            mujoco.mj_step(m, d, task.frame_skip)
            peak = max(peak, d.qvel[m.joint("rootz").dofadr[0]])
        speeds[contacts] = peak
    assert speeds["erp"] > 1.5 * speeds["stiff"] > 0, speeds
