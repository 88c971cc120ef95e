"""The pybullet backend runs the paper walkers in pybullet-gym's own world: checked step by step against
trajectories recorded once from pybullet-gym's HopperMuJoCoEnv-v0 and HalfCheetahMuJoCoEnv-v0 themselves
(tests/data/pybullet_gym/README.md says how they were made).

Each recording is 100 resets in sequence on one environment, as the authors' trainer ran its episodes, each
followed by 60 uniform random actions; kept are the first 24 and up to 8 later ones that start more than 2 cm
inside the floor (`reset`: the index of each in the sequence). Per reset: PyBullet's joint states after every step
(float64), the observations the environment returned (float32), and how many steps a second instance of the same
environment, replaying the same resets and actions, agreed with the first to 1e-6 (`self_agreement`): the
original's own reproducibility.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from mbrl_mujoco.sim import make_sim
from mbrl_mujoco.tasks import get_task

pytest.importorskip("pybullet", reason="the pybullet backend needs pybullet")
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

DATA = Path(__file__).parent / "data" / "pybullet_gym"
WALKERS = ("hopper", "half_cheetah")


def replay(name: str) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """The recording of `name`, and our pybullet backend's replay of it: the largest joint-state error
    `(resets × steps)` after each step (the reset itself as step 0) and the observations `(resets × steps × obs)`."""
    rec = dict(np.load(DATA / f"{name}.npz"))
    task = get_task(name, variant="paper")
    m = task.model
    qpos_adr = [int(m.joint(j).qposadr[0]) for j in task.joints]
    qvel_adr = [int(m.joint(j).dofadr[0]) for j in task.joints]
    resets, steps = rec["actions"].shape[:2]
    error = np.zeros((resets, steps + 1))
    obs = np.zeros((resets, steps + 1, task.obs_dim))
    with make_sim(task, 1, "pybullet") as sim:
        layout = sim.layout
        for e in range(resets):
            sim.reset([np.random.default_rng(0)], episode=int(rec["reset"][e]))  # that reset of pybullet-gym's
            qpos, qvel = m.qpos0.copy(), np.zeros(m.nv)
            qpos[qpos_adr], qvel[qvel_adr] = rec["qpos"][e, 0], rec["qvel"][e, 0]
            obs[e, 0] = sim.set_state(sim.state_row(qpos, qvel)[None])[0]
            for t, action in enumerate(rec["actions"][e], start=1):
                obs[e, t] = sim.step(action[None])[0]
                state = sim.get_state()[0]
                error[e, t] = max(
                    np.abs(state[layout.qpos][qpos_adr] - rec["qpos"][e, t]).max(),
                    np.abs(state[layout.qvel][qvel_adr] - rec["qvel"][e, t]).max(),
                )
    return rec, error, obs


def depth_at_reset(name: str, qpos: np.ndarray) -> np.ndarray:
    """How deep `(resets)` each recorded reset starts inside the floor (m), from MuJoCo's contacts."""
    task = get_task(name, variant="paper")
    m, d = task.model, mujoco.MjData(task.model)
    adr = [int(m.joint(j).qposadr[0]) for j in task.joints]
    depth = []
    for q in qpos:
        d.qpos[:] = m.qpos0
        d.qpos[adr] = q
        mujoco.mj_forward(m, d)
        depth.append(max((-d.contact[i].dist for i in range(d.ncon)), default=0.0))
    return np.array(depth)


@pytest.fixture(scope="module", params=WALKERS)
def replayed(request):
    return request.param, *replay(request.param)


def test_the_recordings_hold_launched_and_unlaunched_resets(replayed):
    """The premise: some resets start with a foot more than 2 cm inside the floor, and contact ERP 0.9 throws them
    out (the hopper's up at 2-10 m/s), most start clear of it."""
    name, rec, _, _ = replayed
    deep = depth_at_reset(name, rec["qpos"][:, 0]) > 0.02
    assert 6 <= deep.sum() <= len(deep) / 2
    if name == "hopper":
        assert np.median(rec["qvel"][deep, 1, 1]) > 5.0  # PyBullet's default ERP 0.2 gives no launch (launch_erp.py)


def test_first_steps_equal_pybullet_gyms_from_every_reset(replayed):
    """Every reset, launched or not: the joint states equal the original's to 1e-4 for five steps (1e-5 on all but
    the rare reset deep in the floor), and the observations to float32 rounding after the first step."""
    name, rec, error, obs = replayed
    assert error[:, 1:6].max() < 1e-4, name
    assert np.median(error[:, 1:6]) < 1e-6, name
    scale = np.abs(rec["observations"][:, 1]).max(axis=1, keepdims=True)
    np.testing.assert_allclose(obs[:, 1], rec["observations"][:, 1], rtol=0, atol=1e-4 * max(1.0, scale.max()))


@pytest.mark.parametrize("name", WALKERS)
def test_launched_and_unlaunched_resets_follow_pybullet_gym_for_fifty_steps(name):
    """Contacts are chaotic: a difference of 1e-9 grows to metres per second within tens of steps (two instances of
    pybullet-gym's own cheetah, the same resets and actions, part after 1-61 steps; README beside the data). Ours
    stays within 1e-4 of the original for ten steps on most resets, and within 1e-3 for all fifty steps on at least
    three launched and two unlaunched resets of each walker (PyBullet's default world: none)."""
    rec, error, _ = replay(name)
    assert np.median(error[:, 10]) < 1e-5
    assert (error[:, 1:11].max(axis=1) < 1e-4).mean() > 0.8
    followed = error[:, 1:51].max(axis=1) < 1e-3
    launched = depth_at_reset(name, rec["qpos"][:, 0]) > 0.02
    assert (followed & launched).sum() >= 3
    assert (followed & ~launched).sum() >= 2


def test_the_cheetahs_floor_rolls_from_the_second_reset_and_a_bad_episode_is_refused():
    """pybullet-gym's cheetah gives its floor rolling and spinning friction 0.1 from its second reset on (half_cheetah.py
    passes the floor's body index): the episode's index from 0 decides it, or without one the simulator's own count."""
    task = get_task("half_cheetah", variant="paper")
    with make_sim(task, 1, "pybullet") as sim:
        world = sim._worlds[0]
        floor = world._world_geoms[0][0]

        def rolling():
            info = sim.pb.getDynamicsInfo(floor, -1, physicsClientId=world.client)
            return info[6], info[7]  # rolling, spinning

        rng = [np.random.default_rng(0)]
        sim.reset(rng, episode=0)
        assert rolling() == (0.0, 0.0)
        sim.reset(rng, episode=1)
        assert rolling() == pytest.approx((0.1, 0.1))
        sim.reset(rng, episode=0)
        assert rolling() == (0.0, 0.0)
        sim.reset(rng)  # the second reset the simulator counts after the one above
        assert rolling() == pytest.approx((0.1, 0.1))
        before = sim.get_state()
        with pytest.raises(ValueError, match="episode must be an index from 0, got -1"):
            sim.reset(rng, episode=-1)
        np.testing.assert_array_equal(sim.get_state(), before)
