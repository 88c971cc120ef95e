"""The MuJoCo backend, parametrised over the task registry (dm_control-style) plus two toy tasks.

The toys exercise what the real tasks might not: contacts and joint limits (so the solver's warm start matters),
position- and acceleration-stage sensors (so the sensors' one-step lag matters), and a post_step correction on a
model with constraints (so rollout must take its exact fallback path).
"""

from __future__ import annotations

from functools import cached_property

import mujoco
import numpy as np
import pytest

from mbrl_mujoco.sim import BACKENDS, make_sim
from mbrl_mujoco.sim.mujoco_sim import MujocoSim
from mbrl_mujoco.tasks import Task, all_variants, get_task

TOY_XML = """
<mujoco model="toy_hopper">
  <option timestep="0.005"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 .1"/>
    <body name="torso" pos="0 0 0.45">
      <joint name="rootx" type="slide" axis="1 0 0"/>
      <joint name="rootz" type="slide" axis="0 0 1"/>
      <joint name="hip" type="hinge" axis="0 1 0" range="-1 1"/>
      <geom name="torso" type="capsule" fromto="0 0 0 0 0 0.3" size="0.05"/>
      <body name="leg">
        <joint name="knee" type="hinge" axis="0 1 0" range="-1.5 0.2"/>
        <geom name="leg" type="capsule" fromto="0 0 0 0.1 0 -0.4" size="0.04"/>
        <site name="foot" pos="0.1 0 -0.4" size="0.05"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="hip" gear="10" ctrlrange="-1 1"/>
    <motor joint="knee" gear="10" ctrlrange="-1 1"/>
  </actuator>
  <sensor>
    <framepos objtype="site" objname="foot"/>
    <touch site="foot"/>
    <jointlimitfrc joint="knee"/>
  </sensor>
</mujoco>
"""


class ToyHopper(Task):
    """A two-joint hopper that falls onto a floor: contacts, limits, and sensors of every stage."""

    name = "toy_hopper"
    xml_file = ""
    gym_id = ""
    obs_names = ("z", "hip", "knee", "vx", "vz", "vhip", "vknee", "foot_x", "foot_y", "foot_z", "touch", "knee_limit")
    frame_skip = 4
    horizon = 20
    episodes = 2
    reward_formula = "vx"

    @cached_property
    def model(self) -> mujoco.MjModel:
        return mujoco.MjModel.from_xml_string(TOY_XML)

    def observation(self, qpos, qvel, sensordata):
        return np.concatenate([qpos[..., 1:], qvel, sensordata], axis=-1)

    def reset_state(self, rng):
        model = self.model
        return model.qpos0 + rng.uniform(-0.1, 0.1, model.nq), rng.uniform(-0.1, 0.1, model.nv)

    def reward_terms(self, obs, act):
        return {"forward": obs[..., self.obs.vx]}


class ToyClippedHopper(ToyHopper):
    """The toy with a speed clip after each control step, like the pendulum's but on a model with constraints."""

    name = "toy_clipped_hopper"

    def post_step(self, qpos, qvel, dt):
        qvel[..., 3] = np.clip(qvel[..., 3], -0.5, 0.5)


TOY_TASKS = {"toy_hopper": ToyHopper, "toy_clipped_hopper": ToyClippedHopper}
ALL_TASKS = tuple(f"{name}:{variant}" for name, variant in all_variants()) + tuple(TOY_TASKS)


def make_task(name: str) -> Task:
    """The task called `name`: a toy task of this file or one from the registry."""
    if name in TOY_TASKS:
        return TOY_TASKS[name]()
    return get_task(*name.split(":"))


def random_actions(task: Task, rng: np.random.Generator, shape: tuple[int, ...], *, beyond: float = 1.0) -> np.ndarray:
    """Uniform actions in the box widened by the factor `beyond` about its centre (beyond > 1: some are clipped)."""
    centre, half = (task.act_high + task.act_low) / 2, (task.act_high - task.act_low) / 2
    return centre + beyond * half * rng.uniform(-1, 1, (*shape, task.act_dim))


def started_sim(task: Task, n_copies: int, seed: int = 0, warmup: int = 5, **kwargs) -> MujocoSim:
    """A simulator reset from seeds seed, seed+1, ... and stepped `warmup` random control steps."""
    sim = MujocoSim(task, n_copies, **kwargs)
    sim.reset([np.random.default_rng(seed + k) for k in range(n_copies)])
    rng = np.random.default_rng(seed + 1000)
    for _ in range(warmup):
        sim.step(random_actions(task, rng, (n_copies,)))
    return sim


@pytest.fixture(params=ALL_TASKS)
def task(request) -> Task:
    return make_task(request.param)


def test_observations_are_finite_and_shaped(task):
    sim = MujocoSim(task, 3)
    obs = sim.reset([np.random.default_rng(k) for k in range(3)])
    assert obs.shape == (3, task.obs_dim)
    rng = np.random.default_rng(0)
    for _ in range(10):
        obs = sim.step(random_actions(task, rng, (3,)))
        assert obs.shape == (3, task.obs_dim) and obs.dtype == np.float64
        assert np.isfinite(obs).all()
    np.testing.assert_array_equal(sim.observation(), obs)


def test_same_seed_same_trajectory(task):
    def trajectory(seed):
        sim = MujocoSim(task, 2)
        observations = [sim.reset([np.random.default_rng(seed), np.random.default_rng(seed + 1)])]
        rng = np.random.default_rng(seed)
        observations += [sim.step(random_actions(task, rng, (2,))) for _ in range(10)]
        return np.stack(observations)

    np.testing.assert_array_equal(trajectory(3), trajectory(3))
    assert not np.array_equal(trajectory(3), trajectory(4))


def test_copies_stepped_together_equal_copies_stepped_one_by_one(task):
    n_copies, rng = 3, np.random.default_rng(1)
    actions = random_actions(task, rng, (12, n_copies), beyond=1.5)
    together = MujocoSim(task, n_copies)
    together.reset([np.random.default_rng(10 + k) for k in range(n_copies)])
    joint = np.stack([together.step(a) for a in actions])
    for k in range(n_copies):
        alone = MujocoSim(task, 1)
        alone.reset([np.random.default_rng(10 + k)])
        separate = np.stack([alone.step(a[k : k + 1]) for a in actions])[:, 0]
        np.testing.assert_array_equal(joint[:, k], separate)


def test_state_round_trip_restores_observation_and_future(task):
    sim = started_sim(task, 2)
    states, obs = sim.get_state(), sim.observation()
    assert states.shape == (2, sim.nstate)
    rng = np.random.default_rng(2)
    actions = random_actions(task, rng, (8, 2))
    future = np.stack([sim.step(a) for a in actions])
    np.testing.assert_array_equal(sim.set_state(states), obs)
    np.testing.assert_array_equal(sim.observation(), obs)
    np.testing.assert_array_equal(sim.get_state(), states)
    # a fresh simulator set to those states continues the same trajectory, bit for bit
    other = MujocoSim(task, 2)
    np.testing.assert_array_equal(other.set_state(states), obs)
    np.testing.assert_array_equal(np.stack([other.step(a) for a in actions]), future)


@pytest.mark.parametrize("nthread", [1, 2])
def test_rollout_equals_reference_loop_and_stepping(task, nthread):
    sim = started_sim(task, 4, nthread=nthread)
    states, obs = sim.get_state(), sim.observation()
    rng = np.random.default_rng(3)
    # 24 sequences from the 4 states, 6 control steps each, some actions outside the box
    starts = np.repeat(states, 6, axis=0)
    actions = random_actions(task, rng, (24, 6), beyond=1.3)
    rolled = sim.rollout(starts, actions)
    assert rolled.shape == (24, 6, task.obs_dim)
    np.testing.assert_array_equal(rolled, sim._rollout_reference(starts, np.clip(actions, task.act_low, task.act_high)))
    # the copies were not touched ...
    np.testing.assert_array_equal(sim.get_state(), states)
    np.testing.assert_array_equal(sim.observation(), obs)
    # ... and stepping them gives what was rolled out for the sequences that start from them (every 6th)
    stepped = np.stack([sim.step(actions[::6, t]) for t in range(6)], axis=1)
    np.testing.assert_array_equal(rolled[::6], stepped)


def test_rollout_is_reusable_and_handles_empty_batches(task):
    sim = started_sim(task, 2, nthread=2)
    states, rng = sim.get_state(), np.random.default_rng(4)
    actions = random_actions(task, rng, (2, 3))
    first = sim.rollout(states, actions)
    np.testing.assert_array_equal(sim.rollout(states, actions), first)
    assert sim.rollout(states[:0], actions[:0]).shape == (0, 3, task.obs_dim)
    assert sim.rollout(states, actions[:, :0]).shape == (2, 0, task.obs_dim)


# ---------------------------------------------------------------- bad input


def test_wrong_action_shape_names_the_expected_shape(task):
    sim = started_sim(task, 3)
    before = sim.get_state()
    with pytest.raises(ValueError, match=rf"\(3, {task.act_dim}\)"):
        sim.step(np.zeros((2, task.act_dim)))
    with pytest.raises(ValueError, match=rf"\(3, {task.act_dim}\)"):
        sim.step(np.zeros((3, task.act_dim + 1)))
    with pytest.raises(ValueError, match=rf"\(5, 4, {task.act_dim}\)"):
        sim.rollout(np.repeat(before[:1], 5, axis=0), np.zeros((5, 4, task.act_dim + 1)))
    np.testing.assert_array_equal(sim.get_state(), before)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_are_rejected_and_change_nothing(task, bad):
    sim = started_sim(task, 3)
    states, obs = sim.get_state(), sim.observation()
    actions = np.zeros((3, task.act_dim))
    actions[2, -1] = bad  # only the last copy's action is bad: the first two must not have moved either
    with pytest.raises(ValueError, match="NaN or infinite"):
        sim.step(actions)
    with pytest.raises(ValueError, match="NaN or infinite"):
        sim.rollout(states, actions[:, None, :])
    np.testing.assert_array_equal(sim.get_state(), states)
    np.testing.assert_array_equal(sim.observation(), obs)
    # still usable, and stepping on from here is what an untouched simulator does
    fine = np.zeros((3, task.act_dim))
    reference = MujocoSim(task, 3)
    reference.set_state(states)
    np.testing.assert_array_equal(sim.step(fine), reference.step(fine))


def test_out_of_box_actions_are_clipped(task):
    rng = np.random.default_rng(5)
    wild = random_actions(task, rng, (3,), beyond=4.0)
    clipped = np.clip(wild, task.act_low, task.act_high)
    assert not np.array_equal(wild, clipped)
    a, b = started_sim(task, 3), started_sim(task, 3)
    np.testing.assert_array_equal(a.step(wild), b.step(clipped))


def test_bad_states_are_rejected_and_change_nothing(task):
    sim = started_sim(task, 2)
    states, obs = sim.get_state(), sim.observation()
    with pytest.raises(ValueError, match=rf"\(2, {sim.nstate}\)"):
        sim.set_state(states[:, :-1])
    with pytest.raises(ValueError, match=rf"\(2, {sim.nstate}\)"):
        sim.set_state(states[:1])
    broken = states.copy()
    broken[1, 1] = np.nan
    with pytest.raises(ValueError, match="NaN or infinite"):
        sim.set_state(broken)
    with pytest.raises(ValueError, match="NaN or infinite"):
        sim.rollout(broken, np.zeros((2, 1, task.act_dim)))
    np.testing.assert_array_equal(sim.get_state(), states)
    np.testing.assert_array_equal(sim.observation(), obs)


def test_reset_needs_one_generator_per_copy():
    sim = MujocoSim(ToyHopper(), 3)
    with pytest.raises(ValueError, match="one generator per copy"):
        sim.reset([np.random.default_rng(0)])


def test_unknown_backend_lists_valid_backends():
    with pytest.raises(ValueError, match="valid backends: mujoco, pybullet") as error:
        make_sim(ToyHopper(), 1, "bullet3")
    assert all(name in str(error.value) for name in BACKENDS)


def test_make_sim_builds_the_mujoco_backend():
    sim = make_sim(ToyHopper(), 2, "mujoco")
    assert isinstance(sim, MujocoSim) and sim.n_copies == 2


def test_toy_exercises_warm_start_and_lagging_sensors():
    """Guards the toys' purpose: were warm start and sensor lag irrelevant here, the tests above would prove less."""
    task = ToyHopper()
    sim = started_sim(task, 1, warmup=20)
    data = sim._data[0]
    assert data.ncon > 0 and np.abs(data.qacc_warmstart).max() > 0
    fresh = mujoco.MjData(task.model)
    mujoco.mj_setState(task.model, fresh, sim.get_state()[0, sim.layout.physics], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_forward(task.model, fresh)
    assert not np.array_equal(fresh.sensordata, data.sensordata)  # recomputed sensors differ from step()'s


def test_rollout_applies_the_pendulums_speed_clip_exactly():
    task = make_task("pendulum")
    sim = MujocoSim(task, 4, nthread=2)
    sim.reset([np.random.default_rng(k) for k in range(4)])
    states = sim.get_state()
    states[:, sim.layout.qpos] = [[1.5], [-1.5], [0.5], [3.0]]  # tipped over, and fast: the clip must act
    states[:, sim.layout.qvel] = [[7.5], [-7.5], [7.9], [0.0]]
    actions = np.repeat(np.array([[2.0], [-2.0], [2.0], [2.0]])[:, None, :], 10, axis=1)
    rolled = sim.rollout(states, actions)
    np.testing.assert_array_equal(rolled, sim._rollout_reference(states, actions))
    speed = rolled[..., task.obs.theta_dot]
    assert np.abs(speed).max() == task.max_speed and (np.abs(speed) == task.max_speed).sum() > 3
    sim.set_state(states)
    np.testing.assert_array_equal(np.stack([sim.step(actions[:, t]) for t in range(10)], axis=1), rolled)
