"""The tasks as dm_control environments: `load("hopper")` is a `control.Environment` with dm_env's TimeStep API."""

from __future__ import annotations

import collections

import numpy as np
import torch

from mbrl_mujoco import rendering

# dm_control picks its OpenGL backend once, when imported, trying GLFW first: on a machine without a display that
# prints GLFW errors. Chosen here first, it renders offscreen there (EGL, OSMesa), or raises RuntimeError when asked
# to render where no backend works.
rendering.choose_backend()

from dm_control import mujoco  # noqa: E402
from dm_control.rl import control  # noqa: E402
from dm_env import specs  # noqa: E402

from mbrl_mujoco.tasks import Task, get_task  # noqa: E402

OBSERVATIONS = control.FLAT_OBSERVATION_KEY
"""The one entry of the observation dict, `'observations'`: the task's observation, laid out as `task.obs_names`."""


class ControlTask(control.Task):
    """Any task of `mbrl_mujoco.tasks` as a dm_control task, on a `mujoco.Physics` loaded from `task.xml_path`.

    As in the gymnasium environment (`mbrl_mujoco.gym_envs.TaskEnv`): the reward of a step is the paper's
    r(s_t, a_t) on the observation *before* the step and the action clipped to the box; actions must have shape
    `(act_dim,)` and be finite; `task.post_step` follows each control step; episodes start from the task's reset
    distribution, drawn from `random` (an `np.random.Generator` or a seed). The task never terminates: the
    environment's time limit ends each episode.
    """

    def __init__(self, task: Task, *, random: int | np.random.Generator | None = None):
        self.task = task
        self.random = np.random.default_rng(random)  # a Generator passes through unchanged
        self._reward = 0.0

    def initialize_episode(self, physics: mujoco.Physics) -> None:
        # Called inside physics.reset_context(), which resets the data before and runs mj_forward after.
        qpos, qvel = self.task.reset_state(self.random)
        physics.data.qpos[:] = qpos
        physics.data.qvel[:] = qvel

    def before_step(self, action, physics: mujoco.Physics) -> None:
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (self.task.act_dim,):
            raise ValueError(f"action must have shape ({self.task.act_dim},) for {self.task.name}, got {action.shape}")
        if not np.isfinite(action).all():
            raise ValueError(f"action must be finite, got {action}")
        action = np.clip(action, self.task.act_low, self.task.act_high)
        # Read from the physics, not cached, so that a state set through `physics` is the one rewarded.
        obs = self._observe(physics)
        self._reward = float(self.task.reward(torch.from_numpy(obs), torch.from_numpy(action)))
        physics.set_control(action)

    def after_step(self, physics: mujoco.Physics) -> None:
        if self.task.post_step is not None:
            self.task.post_step(physics.data.qpos, physics.data.qvel, self.task.dt)

    def get_reward(self, physics: mujoco.Physics) -> float:
        return self._reward

    def get_observation(self, physics: mujoco.Physics) -> collections.OrderedDict:
        return collections.OrderedDict([(OBSERVATIONS, self._observe(physics))])

    def observation_spec(self, physics: mujoco.Physics) -> collections.OrderedDict:
        shape = (self.task.obs_dim,)
        return collections.OrderedDict([(OBSERVATIONS, specs.Array(shape, np.float64, name=OBSERVATIONS))])

    def action_spec(self, physics: mujoco.Physics) -> specs.BoundedArray:
        return specs.BoundedArray((self.task.act_dim,), np.float64, self.task.act_low, self.task.act_high,
                                  name="action")

    def _observe(self, physics: mujoco.Physics) -> np.ndarray:
        data = physics.data
        return np.asarray(self.task.observation(data.qpos, data.qvel, data.sensordata), dtype=np.float64)


def load(
    task: str | Task,
    *,
    variant: str | None = None,
    random: int | np.random.Generator | None = None,
    horizon: int | None = None,
    **task_options,
) -> control.Environment:
    """The task `task` (a name of `mbrl_mujoco.tasks`, or a Task) as a dm_control environment.

    `variant` (default: the default variant) and `task_options` go to `get_task`; `random` seeds the resets (as
    `reset(seed=...)` does the gymnasium environment's: the same seed gives the same episodes). Each episode is
    `horizon` control steps (default: the task's), its last step a LAST with discount 1.0. `env.physics` gives
    named access to the simulation (`env.physics.named.data.qpos["rootz"]`).
    """
    if isinstance(task, str):
        task = get_task(task, **task_options) if variant is None else get_task(task, variant, **task_options)
    horizon = task.horizon if horizon is None else int(horizon)
    if horizon < 1:
        raise ValueError(f"horizon must be at least 1 control step, got {horizon}")
    physics = mujoco.Physics.from_xml_path(str(task.xml_path))
    return control.Environment(
        physics,
        ControlTask(task, random=random),
        time_limit=_time_limit(horizon, task.dt),
        n_sub_steps=task.frame_skip,
        # mj_step as gymnasium and our simulators call it: the legacy step's closing mj_step1 would refresh the
        # position and velocity sensors, which the observations read as mj_step leaves them.
        legacy_step=False,
    )


def _time_limit(steps: int, dt: float) -> float:
    """`steps` control steps of `dt` in seconds, lowered by ulps where needed so that `control.Environment`, which
    divides it by dt again and ends the episode when the step count reaches the quotient, ends it after exactly
    `steps` steps: (n·dt)/dt exceeds n for many n (3 steps of 0.05 s give 3.0000000000000004)."""
    limit = steps * dt
    while limit / dt > steps:
        limit = float(np.nextafter(limit, 0.0))
    return limit
