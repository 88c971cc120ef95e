"""The gymnasium environments `mbrl_mujoco/<Name>-v0`, parameterised over the task registry."""

from __future__ import annotations

import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import mbrl_mujoco  # noqa: F401  registers the environments
from mbrl_mujoco.gym_envs import register_all
from mbrl_mujoco.tasks import all_variants, task_class


def make(name: str):
    return gym.make(task_class(*name.split(":")).gym_id)


@pytest.fixture(params=[f"{name}:{variant}" for name, variant in all_variants()])
def name(request):
    """'task:variant' of every registered variant."""
    return request.param


def test_check_env(name):
    env = make(name)
    with warnings.catch_warnings():
        # gymnasium's advice on unbounded observation boxes and unnormalised action boxes: ours are the tasks' own.
        warnings.filterwarnings("ignore", message=".*(infinity|symmetric and normalized).*")
        check_env(env.unwrapped, skip_render_check=True)  # rendering: tests/test_rendering.py, without a display


def test_registration_is_idempotent(name):
    cls = task_class(*name.split(":"))
    spec = gym.spec(cls.gym_id)
    register_all()
    register_all()
    assert gym.spec(cls.gym_id) is spec
    assert spec.max_episode_steps == cls.horizon


def test_info_terms_sum_to_the_paper_reward_on_the_current_observation(name):
    env = make(name)
    task = env.unwrapped.task
    obs, _ = env.reset(seed=1)
    env.action_space.seed(1)
    for _ in range(20):
        action = env.action_space.sample()
        next_obs, reward, _, _, info = env.step(action)
        terms = {k: v for k, v in info.items() if k.startswith("reward_")}
        assert set(terms) == {f"reward_{t}" for t in task.reward_terms(torch.zeros(task.obs_dim), torch.zeros(1))}
        assert sum(terms.values()) == pytest.approx(reward, rel=1e-12, abs=1e-12)
        expected = task.reward(torch.from_numpy(obs), torch.from_numpy(action.astype(np.float64)))
        assert reward == pytest.approx(float(expected), rel=1e-12, abs=1e-12)
        obs = next_obs


def test_truncates_at_the_horizon_and_never_terminates(name):
    env = make(name)
    horizon = env.unwrapped.task.horizon
    env.reset(seed=0)
    env.action_space.seed(0)
    for t in range(1, horizon + 1):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (t == horizon)


def test_unwrapped_exposes_model_data_and_set_state(name):
    env = make(name)
    env.reset(seed=0)
    sim = env.unwrapped
    rng = np.random.default_rng(0)
    qpos = sim.init_qpos + rng.uniform(-0.05, 0.05, sim.model.nq)
    qvel = rng.uniform(-0.05, 0.05, sim.model.nv)
    sim.set_state(qpos, qvel)
    np.testing.assert_array_equal(sim.data.qpos, qpos)
    np.testing.assert_array_equal(sim.data.qvel, qvel)
    # the next reward is computed on the observation of the state just set
    action = np.zeros(sim.task.act_dim)
    obs = torch.from_numpy(sim.task.observation(qpos, qvel, sim.data.sensordata))
    expected = sim.task.reward(obs, torch.zeros(sim.task.act_dim))
    assert env.step(action)[1] == pytest.approx(float(expected), rel=1e-12, abs=1e-12)


def test_same_seed_same_trajectory(name):
    def run():
        env = make(name)
        obs = [env.reset(seed=3)[0]]
        rng = np.random.default_rng(3)
        low, high = env.unwrapped.task.act_low, env.unwrapped.task.act_high
        obs += [env.step(rng.uniform(low, high))[0] for _ in range(30)]
        return np.array(obs)

    first = run()
    assert np.isfinite(first).all() and first.shape == (31, task_class(*name.split(":"))().obs_dim)
    np.testing.assert_array_equal(first, run())


def test_bad_actions(name):
    env = make(name).unwrapped
    env.reset(seed=0)
    act_dim, high = env.task.act_dim, env.task.act_high
    qpos, qvel = env.data.qpos.copy(), env.data.qvel.copy()
    with pytest.raises(ValueError, match=rf"shape \({act_dim},\)"):
        env.step(np.zeros(act_dim + 1))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(act_dim, np.nan))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(act_dim, np.inf))
    np.testing.assert_array_equal(env.data.qpos, qpos)  # the rejected calls left the state alone
    np.testing.assert_array_equal(env.data.qvel, qvel)
    # out-of-box actions are clipped to the box, in the dynamics and in the reward. The whole integration state
    # (warm start included) is restored between the two, so that contact solves start alike.
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(env.model, spec))
    mujoco.mj_getState(env.model, env.data, state, spec)
    beyond = env.step(10 * high)
    mujoco.mj_setState(env.model, env.data, state, spec)
    env.set_state(qpos, qvel)
    inside = env.step(high)
    np.testing.assert_array_equal(beyond[0], inside[0])
    assert beyond[1] == inside[1]


def test_unknown_task_names_the_valid_ones():
    from mbrl_mujoco.gym_envs import TaskEnv

    with pytest.raises(ValueError, match="valid tasks: pendulum, inverted_pendulum"):
        TaskEnv("cartpole")
