"""The dm_control environments of `mbrl_mujoco.dm_envs`: dm_env's own conformance tests over every task and variant,
and step-for-step agreement with the gymnasium environments."""

from __future__ import annotations

import unittest

import dm_env
import gymnasium as gym
import numpy as np
import pytest
from dm_env import test_utils

import mbrl_mujoco  # noqa: F401  registers the gymnasium environments
from mbrl_mujoco.dm_envs import OBSERVATIONS, _time_limit, load
from mbrl_mujoco.tasks import all_variants, task_class

VARIANTS = [f"{name}:{variant}" for name, variant in all_variants()]
SHORT = 3
"""Steps per episode in the conformance tests: enough for LAST and the FIRST after it, and a step count whose
seconds do not divide back exactly (3 · 0.05 / 0.05 > 3), which the time limit must still end on."""


class _Conformance(test_utils.EnvironmentTestMixin):
    """dm_env's conformance tests on one (task, variant), with episodes of SHORT steps so that the action sequence
    crosses two episode ends."""

    task: str
    variant: str

    def make_object_under_test(self):
        return load(self.task, variant=self.variant, random=0, horizon=SHORT)

    def make_action_sequence(self):
        spec = self.environment.action_spec()
        rng = np.random.default_rng(0)
        for _ in range(2 * SHORT + 3):
            yield rng.uniform(spec.minimum, spec.maximum)


def _conformance_case(name: str, variant: str) -> type:
    case = type(f"TestConformance_{name}_{variant}", (_Conformance, unittest.TestCase),
                {"task": name, "variant": variant})
    case.__qualname__ = case.__name__
    return case


# pytest cannot parametrise a unittest class, so each (task, variant) gets its own: TestConformance_hopper_paper, ...
for _case in (_conformance_case(name, variant) for name, variant in all_variants()):
    globals()[_case.__name__] = _case
del _case


@pytest.mark.parametrize("name", VARIANTS)
def test_agrees_with_the_gymnasium_environment_over_two_episodes(name):
    """The same seed, the same actions (some outside the box): the same observations, rewards and episode ends,
    through a second reset drawn from the same stream."""
    task, variant = name.split(":")
    gym_env = gym.make(task_class(task, variant).gym_id)
    env = load(task, variant=variant, random=5)
    horizon, spec = gym_env.unwrapped.task.horizon, env.action_spec()
    rng = np.random.default_rng(5)
    for episode in range(2):
        obs, _ = gym_env.reset(seed=5 if episode == 0 else None)
        ts = env.reset() if episode == 0 else env.step(spec.generate_value())  # the step after LAST: a FIRST
        assert ts.first()
        np.testing.assert_allclose(ts.observation[OBSERVATIONS], obs, rtol=1e-9, atol=1e-9)
        for t in range(1, horizon + 1):
            action = 1.2 * rng.uniform(spec.minimum, spec.maximum)
            obs, reward, terminated, truncated, _ = gym_env.step(action)
            ts = env.step(action)
            np.testing.assert_allclose(ts.observation[OBSERVATIONS], obs, rtol=1e-9, atol=1e-9)
            assert ts.reward == pytest.approx(reward, rel=1e-9, abs=1e-9)
            assert ts.discount == 1.0 and not terminated
            assert ts.last() == truncated == (t == horizon)


def test_the_time_limit_ends_the_episode_at_the_step_count():
    for dt in {task_class(name, variant)().dt for name, variant in all_variants()}:
        for steps in range(1, 1001):
            # control.Environment ends the episode once the step count reaches this quotient
            assert steps - 1 < _time_limit(steps, dt) / dt <= steps, (dt, steps)


@pytest.mark.parametrize("name", VARIANTS)
def test_bad_actions_are_refused_and_leave_the_state_alone(name):
    task, variant = name.split(":")
    env = load(task, variant=variant, random=0)
    env.reset()
    act_dim = env.action_spec().shape[0]
    qpos, qvel = env.physics.data.qpos.copy(), env.physics.data.qvel.copy()
    for action in (np.zeros(act_dim + 1), np.zeros((1, act_dim)), np.zeros(())):
        with pytest.raises(ValueError, match=rf"shape \({act_dim},\)"):
            env.step(action)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(act_dim, np.nan))
    np.testing.assert_array_equal(env.physics.data.qpos, qpos)
    np.testing.assert_array_equal(env.physics.data.qvel, qvel)
    assert env.step(np.zeros(act_dim)).mid()  # a refused action does not end the episode


@pytest.mark.parametrize("variant", ["gymnasium", "paper"])
def test_named_physics_access_reads_and_sets_the_state_that_is_observed_and_rewarded(variant):
    env = load("pendulum", variant=variant, random=0)
    ts = env.reset()
    hinge = env.physics.named.data.qpos["hinge"]
    np.testing.assert_allclose(ts.observation[OBSERVATIONS][:2], [np.cos(hinge[0]), np.sin(hinge[0])])
    with env.physics.reset_context():
        env.physics.named.data.qpos["hinge"] = 0.0  # upright and still: the best state there is
        env.physics.named.data.qvel["hinge"] = 0.0
    assert env.step(np.zeros(1)).reward == 0.0
    spec = env.action_spec()
    np.testing.assert_array_equal(env.physics.named.model.actuator_ctrlrange["torque"], [spec.minimum[0], spec.maximum[0]])


def test_specs_follow_the_task():
    env = load("half_cheetah", variant="paper")
    task = env.task.task
    assert env.observation_spec()[OBSERVATIONS].shape == (task.obs_dim,) == (len(task.obs_names),)
    spec = env.action_spec()
    assert isinstance(spec, dm_env.specs.BoundedArray) and spec.shape == (task.act_dim,)
    np.testing.assert_array_equal(spec.minimum, task.act_low)
    np.testing.assert_array_equal(spec.maximum, task.act_high)
    assert env.control_timestep() == pytest.approx(task.dt, rel=1e-15)


def test_a_plugin_task_ends_its_episodes_at_its_own_horizon():
    env = load("test_task_plugins:ShortPendulum", random=0)  # its MJCF found beside the class that names it
    env.reset()
    steps = [env.step(np.zeros(1)) for _ in range(40)]
    assert [ts.last() for ts in steps] == [False] * 39 + [True]


def test_task_options_and_bad_arguments():
    assert load("hopper", height_mode="mbbl").task.task.height_mode == "mbbl"
    with pytest.raises(ValueError, match="valid tasks: pendulum"):
        load("cartpole")
    with pytest.raises(ValueError, match="valid variants: gymnasium, paper"):
        load("hopper", variant="v5")
    with pytest.raises(ValueError, match="at least 1"):
        load("hopper", horizon=0)
