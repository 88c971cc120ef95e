"""The paper variants of the inverted pendulum and the double pendulum: pybullet-gym's InvertedPendulumMuJoCoEnv-v0
and InvertedDoublePendulumMuJoCoEnv-v0, which PyBullet ran for the paper, rebuilt on MuJoCo.

Each parameter has a test that fails when it regresses (control period, gravity, gain and action box, limits,
PyBullet's masses and inertias, reset, observation layout, reward), and the dynamics are checked against two
independent references over 100 steps: the equations of motion written out below with PyBullet's constants
(semi-implicit Euler, Bullet's link damping), and PyBullet itself loading a model described the way pybullet-gym's
files describe it, with pybullet-gym's scene settings.
"""

from __future__ import annotations

import math
import os
import tempfile
import warnings
from dataclasses import dataclass

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch

from mbrl_mujoco.profiles import resolve_config
from mbrl_mujoco.sim import make_sim
from mbrl_mujoco.tasks import get_task, task_class, task_variants
from mbrl_mujoco.tasks.inverted_double_pendulum_paper import InvertedDoublePendulumPaper
from mbrl_mujoco.tasks.inverted_pendulum_paper import InvertedPendulumPaper

NAMES = ("inverted_pendulum", "inverted_double_pendulum")

# --- PyBullet's numbers, as measured (getDynamicsInfo, getJointInfo, getPhysicsEngineParameters) ----------------

DT, GRAVITY, LINK_DAMPING = 0.0165, 9.8, 0.04
CART_MASS = 10.47197598009977
CART_INERTIA = (0.06981317528125984, 0.1745329382031496, 0.1745329382031496)


@dataclass(frozen=True)
class Pole:
    mass: float
    inertia: tuple[float, float, float]
    """Principal moments about the centre of mass, in the pole frame's axes (y is the hinge axis)."""
    com: tuple[float, float]
    """Centre of mass (x, z) in the pole frame, from its hinge."""
    next_hinge: tuple[float, float] = (0.0, 0.0)
    """The next pole's hinge (x, z) in this pole's frame."""


@dataclass(frozen=True)
class Spec:
    gain: float
    poles: tuple[Pole, ...]


SPECS = {
    "inverted_pendulum": Spec(
        100.0,
        (Pole(5.018591545810472, (0.26639019844481543, 0.26653950154827094, 0.026650811429848154),
              (0.0005000000237487257, 0.30000001192092896)),),
    ),
    "inverted_double_pendulum": Spec(
        200.0,
        (Pole(4.198739082051421, (0.217564678634353, 0.217564678634353, 0.020223927429446488),
              (0.0, 0.30000001192092896), (0.0, 0.6000000238418579)),
         Pole(4.198739082051421, (0.217564678634353, 0.217564678634353, 0.020223927429446488),
              (0.0, 0.30000001192092896))),
    ),
}  # fmt: skip


# --- The equations of motion, written out ----------------------------------------------------------------------


def _rotate(alpha: float, p) -> np.ndarray:
    """(x, z) of the in-plane vector `p` turned by `alpha` about +y (positive tips +z toward +x)."""
    c, s = math.cos(alpha), math.sin(alpha)
    return np.array([p[0] * c + p[1] * s, -p[0] * s + p[1] * c])


def _dynamics(spec: Spec, q: np.ndarray, qd: np.ndarray, force: float, k: float = LINK_DAMPING):
    """Mass matrix M and generalised force f (M q̈ = f) of the cart and its chain of poles, q = (x, hinge angles
    relative to the previous pole), under a force on the cart, gravity and Bullet's link damping: every link feels
    −m k (1 + |v|) v at its centre of mass and −I_yy k (1 + |ω|) ω (k = 0.04, Bullet's default). Also returns
    f's damping part."""
    n = len(q)
    alpha, alpha_dot = np.cumsum(q[1:]), np.cumsum(qd[1:])  # absolute pole angles and their rates
    M, f, damping = np.zeros((n, n)), np.zeros(n), np.zeros(n)
    M[0, 0] = CART_MASS
    damping[0] = -CART_MASS * k * (1 + abs(qd[0])) * qd[0]
    f[0] = force
    for i, pole in enumerate(spec.poles):
        # the centre of mass is the cart plus the links of poles 0..i-1 plus pole i's own offset, each turned
        arms = [_rotate(alpha[j], spec.poles[j].next_hinge) for j in range(i)] + [_rotate(alpha[i], pole.com)]
        J, curvature = np.zeros((2, n)), np.zeros(2)
        J[0, 0] = 1.0
        for j, arm in enumerate(arms):
            J[:, 1 : j + 2] += np.array([arm[1], -arm[0]])[:, None]  # d(arm)/d(alpha_j); alpha_j = q_1 + … + q_{j+1}
            curvature -= alpha_dot[j] ** 2 * arm  # J̇ q̇
        spin = np.zeros(n)
        spin[1 : i + 2] = 1.0  # d(alpha_i)/dq
        v, omega, i_yy = J @ qd, alpha_dot[i], pole.inertia[1]
        drag = -pole.mass * k * (1 + np.linalg.norm(v)) * v
        twist = -i_yy * k * (1 + abs(omega)) * omega
        M += pole.mass * J.T @ J + i_yy * np.outer(spin, spin)
        f += J.T @ (pole.mass * np.array([0.0, -GRAVITY]) - pole.mass * curvature)
        damping += J.T @ drag + spin * twist
    return M, f + damping, damping


def reference_trajectory(name: str, q0, qd0, actions, link_damping: float = LINK_DAMPING) -> np.ndarray:
    """(qpos, qvel) after each control step: one semi-implicit Euler step of 0.0165 s (velocity, then position)
    under the force gain · clip(a, −1, 1). No joint limit: callers keep the cart clear of the rail's ends."""
    spec = SPECS[name]
    q, qd = np.array(q0, dtype=float), np.array(qd0, dtype=float)
    out = []
    for a in actions:
        M, f, _ = _dynamics(spec, q, qd, spec.gain * float(np.clip(a, -1.0, 1.0)), link_damping)
        qd = qd + DT * np.linalg.solve(M, f)
        q = q + DT * qd
        out.append(np.concatenate([q, qd]))
    return np.array(out)


def mujoco_trajectory(task, q0, qd0, actions) -> np.ndarray:
    """The same through the batched simulator (one copy): qpos and qvel read from its state rows."""
    sim = make_sim(task, 1)
    sim.reset([np.random.default_rng(0)])
    state = sim.get_state()
    state[0, sim.layout.qpos], state[0, sim.layout.qvel] = q0, qd0
    sim.set_state(state)
    out = []
    for a in actions:
        sim.step(np.array([[a]]))
        row = sim.get_state()[0]
        out.append(np.concatenate([row[sim.layout.qpos], row[sim.layout.qvel]]))
    return np.array(out)


def paper(name: str):
    return get_task(name, "paper")


# --- Registration ----------------------------------------------------------------------------------------------


def test_registered_as_the_paper_variants_with_their_gym_ids():
    assert task_class("inverted_pendulum", "paper") is InvertedPendulumPaper
    assert task_class("inverted_double_pendulum", "paper") is InvertedDoublePendulumPaper
    for name in NAMES:
        assert "paper" in task_variants(name) and paper(name).variant == "paper"
    assert InvertedPendulumPaper.gym_id == "mbrl_mujoco/InvertedPendulumPaper-v0"
    assert InvertedDoublePendulumPaper.gym_id == "mbrl_mujoco/InvertedDoublePendulumPaper-v0"


@pytest.mark.parametrize("name", NAMES)
def test_both_profiles_run_the_paper_variant(name):
    for profile in ("paper", "quick"):
        config = resolve_config(name, "det_nn", profile=profile, seeds=(0,), device="cpu")
        assert config.task_options["variant"] == "paper"


@pytest.mark.parametrize("gym_id", [InvertedPendulumPaper.gym_id, InvertedDoublePendulumPaper.gym_id])
def test_gymnasium_episode_runs_its_100_steps_and_never_terminates(gym_id):
    import mbrl_mujoco  # noqa: F401  registers the ids

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(gym_id)
    env.reset(seed=0)
    for t in range(100):
        obs, reward, terminated, truncated, info = env.step(np.ones(1))  # the poles fall: no termination anyway
        assert not terminated and truncated == (t == 99)
        assert reward == pytest.approx(sum(v for k, v in info.items() if k.startswith("reward_")), rel=1e-12)


# --- Parameters ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_control_period_gravity_and_integrator(name):
    task = paper(name)
    assert task.frame_skip == 1 and task.model.opt.timestep == DT and task.dt == DT
    assert task.model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    np.testing.assert_array_equal(task.model.opt.gravity, [0.0, 0.0, -GRAVITY])
    assert task.horizon == 100


@pytest.mark.parametrize("name", NAMES)
def test_masses_and_inertias_are_pybullets(name):
    """PyBullet's numbers, not MuJoCo's: its bounding-box inertia of the fromto capsules is 41 % above the capsule's."""
    model, spec = paper(name).model, SPECS[name]
    np.testing.assert_array_equal(model.body_mass[1:], [CART_MASS] + [p.mass for p in spec.poles])
    np.testing.assert_array_equal(model.body_inertia[1:], [CART_INERTIA] + [p.inertia for p in spec.poles])
    np.testing.assert_array_equal(model.body_ipos[2:, [0, 2]], [p.com for p in spec.poles])
    np.testing.assert_array_equal(model.body_iquat[1:], [[1.0, 0.0, 0.0, 0.0]] * (1 + len(spec.poles)))
    if name == "inverted_double_pendulum":
        np.testing.assert_array_equal(model.body("pole2").pos, [0.0, 0.0, 0.6000000238418579])
    # nothing else acts: no joint damping, armature, friction loss or collisions
    for field in ("dof_damping", "dof_armature", "dof_frictionloss", "geom_contype", "geom_conaffinity"):
        assert not getattr(model, field).any(), field


@pytest.mark.parametrize("name", NAMES)
def test_action_is_gain_times_clipped_action(name):
    task, gain = paper(name), SPECS[name].gain
    np.testing.assert_array_equal(task.act_low, [-1.0])
    np.testing.assert_array_equal(task.act_high, [1.0])
    model, data = task.model, mujoco.MjData(task.model)
    slider = model.joint("slider").dofadr[0]
    for a, force in [(0.4, 0.4 * gain), (1.0, gain), (-7.0, -gain)]:  # the last beyond the box
        data.ctrl[:] = a
        mujoco.mj_forward(model, data)
        assert data.qfrc_actuator[slider] == pytest.approx(force, rel=1e-15)
        assert not np.delete(data.qfrc_actuator, slider).any()
    # the simulator clips to the box as well: 7 acts as 1
    sims = [make_sim(task, 1) for _ in range(2)]
    for sim in sims:
        sim.reset([np.random.default_rng(0)])
    np.testing.assert_array_equal(sims[0].step(np.array([[7.0]])), sims[1].step(np.array([[1.0]])))


def test_the_pole_falls_past_ninety_degrees():
    """The hinge is unlimited (pybullet-gym's file says limited="false"): started at 1 rad with no action, the pole
    falls past π/2, on past π, and θ stays unwrapped in the observation."""
    task = paper("inverted_pendulum")
    assert not task.model.jnt_limited[task.model.joint("hinge").id]
    states = mujoco_trajectory(task, [0.0, 1.0], [0.0, 0.0], np.zeros(100))
    theta = task.observation(states[:, :2], states[:, 2:], np.zeros((100, 0)))[:, task.obs.theta]
    assert (theta > math.pi / 2).any() and theta.max() > math.pi  # through horizontal, the bottom, and beyond


@pytest.mark.parametrize("name", NAMES)
def test_the_slider_limit_follows_bullets_law(name):
    """The slider is limited to ±1 (the double pendulum's margin is PyBullet's: none). Past it by p < 0.04, the
    next velocity is −0.2 p / dt (Bullet's ERP 0.2), within MuJoCo's maximal impedance: the overshoot shrinks by
    0.8 per step."""
    task = paper(name)
    slider = task.model.joint("slider")
    assert slider.limited[0] and tuple(slider.range) == (-1.0, 1.0) and slider.margin[0] == 0.0
    q0, qd0 = np.zeros(task.model.nq), np.zeros(task.model.nv)
    q0[0], qd0[0] = 0.99, 2.0
    traj = mujoco_trajectory(task, q0, qd0, np.zeros(3))
    nq = task.model.nq
    overshoot = traj[0, 0] - 1.0
    assert 0.02 < overshoot < 0.04
    assert traj[1, nq] == pytest.approx(-0.2 * overshoot / DT, rel=2e-3)
    # driven into the limit from rest: the step after the impact keeps 0.8 of the overshoot
    x = mujoco_trajectory(task, np.zeros(nq), np.zeros(task.model.nv), np.ones(40))[:, 0]
    hit = int(np.argmax(x))
    assert 1.02 < x[hit] < 1.04
    assert x[hit + 1] - 1.0 == pytest.approx(0.8 * (x[hit] - 1.0), abs=1e-4)
    if name == "inverted_pendulum":  # and, with the pole hanging on, goes on creeping back while pressed
        np.testing.assert_allclose(x[hit + 2 :] - 1.0, 0.8 ** np.arange(2, len(x) - hit) * (x[hit] - 1.0), atol=1e-4)


@pytest.mark.parametrize("name", NAMES)
def test_reset_moves_only_the_hinges_within_a_tenth(name):
    task = paper(name)
    starts = [task.reset_state(np.random.default_rng(seed)) for seed in range(400)]
    qpos, qvel = np.array([s[0] for s in starts]), np.array([s[1] for s in starts])
    assert not qvel.any() and not qpos[:, 0].any()
    angles = qpos[:, 1:]
    assert (np.abs(angles) <= 0.1).all() and angles.min() < -0.098 and angles.max() > 0.098
    # one uniform draw of the hinge angle(s), as pybullet-gym draws them
    expected = np.random.default_rng(5).uniform(-0.1, 0.1, size=None if name == "inverted_pendulum" else 2)
    np.testing.assert_array_equal(task.reset_state(np.random.default_rng(5))[0][1:], np.atleast_1d(expected))


def test_inverted_pendulum_observation_layout():
    task = paper("inverted_pendulum")
    assert task.obs_names == ("x", "theta", "x_dot", "theta_dot")
    np.testing.assert_array_equal(task.observation(np.array([0.3, 4.0]), np.array([-12.0, 15.0]), np.zeros(0)),
                                  [0.3, 4.0, -12.0, 15.0])  # unwrapped angle, unclipped speeds


def test_inverted_double_pendulum_observation_layout():
    task = paper("inverted_double_pendulum")
    assert task.obs_dim == 11 and task.obs_names[:8] == (
        "x", "sin_theta", "sin_gamma", "cos_theta", "cos_gamma", "x_dot", "theta_dot", "gamma_dot")
    qpos, qvel = np.array([0.3, 2.5, -0.7]), np.array([12.0, -15.0, 3.0])
    expected = [0.3, math.sin(2.5), math.sin(-0.7), math.cos(2.5), math.cos(-0.7), 10.0, -10.0, 3.0, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(task.observation(qpos, qvel, np.zeros(0)), expected, rtol=0, atol=1e-15)
    batched = task.observation(np.tile(qpos, (2, 3, 1)), np.tile(qvel, (2, 3, 1)), np.zeros((2, 3, 0)))
    assert batched.shape == (2, 3, 11)
    np.testing.assert_array_equal(batched[1, 2], task.observation(qpos, qvel, np.zeros(0)))


# --- Rewards ---------------------------------------------------------------------------------------------------


def test_rewards_are_the_papers_on_this_layout():
    gen = torch.Generator().manual_seed(0)
    ip, idp = paper("inverted_pendulum"), paper("inverted_double_pendulum")
    obs = torch.randn(5, 4, generator=gen, dtype=torch.float64) * 3
    torch.testing.assert_close(ip.reward(obs, torch.zeros(5, 1)), -obs[:, 1] ** 2, rtol=0, atol=0)
    obs = torch.randn(5, 11, generator=gen, dtype=torch.float64) * 2
    obs[0, 1:3] = torch.tensor([1.4, -1.2])  # predicted sines beyond ±1 are clamped
    for row in obs:
        theta, gamma = (math.asin(min(1.0, max(-1.0, float(s)))) for s in row[1:3])
        expected = -(theta**2) - gamma**2 - 0.001 * float(row[6]) ** 2 - 0.005 * float(row[7]) ** 2
        assert float(idp.reward(row, torch.zeros(1))) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_reward_terms_sum_to_the_reward(name):
    task = paper(name)
    obs = torch.randn(3, 6, task.obs_dim, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    terms = task.reward_terms(obs, torch.zeros(3, 6, 1))
    assert set(terms) == ({"angle"} if name == "inverted_pendulum" else {"theta", "gamma", "theta_speed", "gamma_speed"})
    torch.testing.assert_close(sum(terms.values()), task.reward(obs, torch.zeros(3, 6, 1)))


# --- Dynamics --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_drag_spheres_give_bullets_link_damping(name):
    """MuJoCo's passive force (the fluid drag on the massless spheres) equals Bullet's link damping, written out,
    at random states."""
    task, spec = paper(name), SPECS[name]
    data, rng = mujoco.MjData(task.model), np.random.default_rng(2)
    for _ in range(20):
        data.qpos[:] = rng.uniform(-3, 3, task.model.nq)
        data.qvel[:] = rng.uniform(-8, 8, task.model.nv)
        mujoco.mj_forward(task.model, data)
        _, _, damping = _dynamics(spec, data.qpos.copy(), data.qvel.copy(), 0.0)
        np.testing.assert_allclose(data.qfrc_passive, damping, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("name, tol", [("inverted_pendulum", 1e-12), ("inverted_double_pendulum", 1e-10)])
def test_dynamics_match_the_written_out_equations_over_100_steps(name, tol):
    """Random actions (some beyond the box), from a tilted, moving start; the cart stays clear of the limits.
    Observed: 6e-15 and 3e-13 (the double pendulum is chaotic, so rounding grows)."""
    task, rng = paper(name), np.random.default_rng(3)
    n = task.model.nq
    q0, qd0 = np.r_[0.1, rng.uniform(-0.2, 0.2, n - 1)], np.r_[-0.3, rng.uniform(-0.5, 0.5, n - 1)]
    actions = rng.uniform(-1.3, 1.3, 100)
    reference = reference_trajectory(name, q0, qd0, actions)
    assert np.abs(reference[:, 0]).max() < 0.9 and np.abs(reference[:, 1:n]).max() > 0.3  # free, and not at rest
    np.testing.assert_allclose(mujoco_trajectory(task, q0, qd0, actions), reference, rtol=0, atol=tol)


def test_without_link_damping_the_dynamics_would_differ():
    """Bullet's link damping matters at this scale, so the test above can see it."""
    task, rng = paper("inverted_pendulum"), np.random.default_rng(4)
    actions = rng.uniform(-1, 1, 100)
    without = reference_trajectory("inverted_pendulum", [0.0, 0.05], [0.0, 0.0], actions, link_damping=0.0)
    ours = mujoco_trajectory(task, [0.0, 0.05], [0.0, 0.0], actions)
    assert np.abs(ours - without).max() > 0.05


# --- PyBullet, loading the model as pybullet-gym did ---------------------------------------------------------

# The two robots as pybullet-gym's MJCF files describe them (our own text of the same description): capsules given
# by size or fromto with inertia left to PyBullet, the defaults PyBullet reads (contype) and those it ignores
# (damping), the slider's limit and the hinges' (no) limits.
_PYBULLET_GYM_LIKE = {
    "inverted_pendulum": """<mujoco model="cart-pole">
  <compiler inertiafromgeom="true"/>
  <default><joint damping="1" limited="true"/><geom contype="0"/></default>
  <worldbody>
    <geom name="rail" type="capsule" quat="0.707 0 0.707 0" size="0.02 1"/>
    <body name="cart">
      <joint name="slider" type="slide" axis="1 0 0" range="-1 1"/>
      <geom name="cart" type="capsule" quat="0.707 0 0.707 0" size="0.1 0.1"/>
      <body name="pole">
        <joint name="hinge" type="hinge" axis="0 1 0" limited="false" range="-90 90"/>
        <geom name="pole" type="capsule" fromto="0 0 0 0.001 0 0.6" size="0.049 0.3"/>
      </body>
    </body>
  </worldbody>
</mujoco>""",
    "inverted_double_pendulum": """<mujoco model="double cart-pole">
  <compiler inertiafromgeom="true"/>
  <default><joint damping="0.05"/><geom contype="0"/></default>
  <worldbody>
    <geom name="rail" type="capsule" quat="0.707 0 0.707 0" size="0.02 1"/>
    <body name="cart">
      <joint name="slider" type="slide" axis="1 0 0" limited="true" margin="0.01" range="-1 1"/>
      <geom name="cart" type="capsule" quat="0.707 0 0.707 0" size="0.1 0.1"/>
      <body name="pole">
        <joint name="hinge" type="hinge" axis="0 1 0"/>
        <geom name="pole" type="capsule" fromto="0 0 0 0 0 0.6" size="0.045 0.3"/>
        <body name="pole2" pos="0 0 0.6">
          <joint name="hinge2" type="hinge" axis="0 1 0"/>
          <geom name="pole2" type="capsule" fromto="0 0 0 0 0 0.6" size="0.045 0.3"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>""",
}


def pybullet_gym_trajectory(name: str, q0, actions) -> np.ndarray:
    """(qpos, qvel) after each step of PyBullet run as pybullet-gym runs it: its scene (gravity 9.8, one step of
    0.0165 s, 5 solver iterations, contact ERP 0.9), its loading flags, its zero-force motors, hinges reset with
    zero velocity, and torque gain · clip(a) on the slider each step. PyBullet's own inertias and link damping."""
    from mbrl_mujoco.sim.pybullet_sim import _quiet_fds, import_pybullet

    pb = import_pybullet()
    with _quiet_fds():
        client = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, 0, -GRAVITY, physicsClientId=client)
        pb.setDefaultContactERP(0.9, physicsClientId=client)
        pb.setPhysicsEngineParameter(fixedTimeStep=DT, numSolverIterations=5, numSubSteps=1, physicsClientId=client)
        with tempfile.TemporaryDirectory() as folder:
            path = os.path.join(folder, "model.xml")
            with open(path, "w") as f:
                f.write(_PYBULLET_GYM_LIKE[name])
            flags = pb.URDF_USE_SELF_COLLISION | pb.URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS
            with _quiet_fds():
                bodies = pb.loadMJCF(path, flags=flags, physicsClientId=client)
        joints = {}
        for body in bodies:
            for j in range(pb.getNumJoints(body, physicsClientId=client)):
                pb.setJointMotorControl2(body, j, pb.POSITION_CONTROL, positionGain=0.1, velocityGain=0.1, force=0,
                                         physicsClientId=client)
                joints[pb.getJointInfo(body, j, physicsClientId=client)[1].decode()] = (body, j)
        names = ["slider", "hinge", "hinge2"][: len(q0) + 1]
        assert pb.getJointInfo(*joints["slider"], physicsClientId=client)[6] == 0.0  # default damping not read
        for joint, angle in zip(names[1:], q0):
            pb.resetJointState(*joints[joint], targetValue=angle, targetVelocity=0.0, physicsClientId=client)
        out = []
        for a in actions:
            force = SPECS[name].gain * float(np.clip(a, -1, 1))
            pb.setJointMotorControl2(*joints["slider"], controlMode=pb.TORQUE_CONTROL, force=force,
                                     physicsClientId=client)
            pb.stepSimulation(physicsClientId=client)
            states = [pb.getJointState(*joints[j], physicsClientId=client)[:2] for j in names]
            out.append([s[0] for s in states] + [s[1] for s in states])
        return np.array(out)
    finally:
        pb.disconnect(physicsClientId=client)


@pytest.mark.parametrize("name, tol", [("inverted_pendulum", 1e-6), ("inverted_double_pendulum", 2e-6)])
def test_dynamics_match_pybullet_run_as_pybullet_gym_ran_it(name, tol):
    """100 steps from pybullet-gym's kind of start (hinges tilted, all at rest) under random actions, and a fall
    from 1 rad with no action. PyBullet reads float32 numbers from its file; observed 4e-8 (single), 4e-7 (double,
    chaotic)."""
    pytest.importorskip("pybullet")
    task, rng = paper(name), np.random.default_rng(6)
    n_hinges = task.model.nq - 1
    for start, actions in [(rng.uniform(-0.1, 0.1, n_hinges), rng.uniform(-1.5, 1.5, 100)),
                           (np.r_[1.0, np.zeros(n_hinges - 1)], np.zeros(100))]:
        theirs = pybullet_gym_trajectory(name, start, actions)
        assert np.abs(theirs[:, 0]).max() < 1.0  # clear of the limits (no margin on either engine)
        ours = mujoco_trajectory(task, np.r_[0.0, start], np.zeros(n_hinges + 1), actions)
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=tol)


@pytest.mark.parametrize("name", NAMES)
def test_limit_impact_matches_pybullet(name):
    """Driven into the rail's end at full force (impact below 2.4 m/s) and held there: the overshoot, the rebound
    and the creep back agree with PyBullet to the 1e-4 that MuJoCo's impedance leaves (observed: positions 3e-6
    and 3e-5, velocities 3e-5 and 2e-4)."""
    pytest.importorskip("pybullet")
    task = paper(name)
    n_hinges = task.model.nq - 1
    actions = np.ones(45 if n_hinges == 1 else 32)
    theirs = pybullet_gym_trajectory(name, np.zeros(n_hinges), actions)
    assert 1.02 < theirs[:, 0].max() < 1.04
    ours = mujoco_trajectory(task, np.zeros(n_hinges + 1), np.zeros(n_hinges + 1), actions)
    np.testing.assert_allclose(ours[:, 0], theirs[:, 0], rtol=0, atol=1e-4)
    np.testing.assert_allclose(ours[:, n_hinges + 1], theirs[:, n_hinges + 1], rtol=0, atol=1e-3)


# --- The simulators --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("backend", ["mujoco", "pybullet"])
def test_make_sim_steps_and_rolls_out(name, backend):
    if backend == "pybullet":
        pytest.importorskip("pybullet")
    task = paper(name)
    sim = make_sim(task, 2, backend)
    obs = sim.reset([np.random.default_rng(0), np.random.default_rng(1)])
    assert obs.shape == (2, task.obs_dim) and np.isfinite(obs).all()
    rng = np.random.default_rng(2)
    for _ in range(5):
        sim.step(rng.uniform(-1, 1, (2, 1)))
    states = sim.get_state()
    actions = rng.uniform(-1, 1, (2, 6, 1))
    rolled = sim.rollout(states, actions)
    assert rolled.shape == (2, 6, task.obs_dim)
    stepped = np.stack([sim.step(actions[:, t]) for t in range(6)], axis=1)
    np.testing.assert_array_equal(rolled, stepped)
