"""Gymnasium registration of the six tasks as `mbrl_mujoco/<Name>-v0`, all served by one generic environment class."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import torch
from gymnasium.envs.mujoco import MujocoEnv
from gymnasium.spaces import Box

from mbrl_mujoco import rendering
from mbrl_mujoco.tasks import TASK_NAMES, Task, get_task, task_class, task_variants

_RENDER_MODES = ["human", "rgb_array", "depth_array", "rgbd_tuple"]


class TaskEnv(MujocoEnv):
    """Any task of `mbrl_mujoco.tasks` as a gymnasium environment: `TaskEnv("hopper")`.

    The physics, observation, reset distribution and reward are the task's: `step` returns the paper's reward
    r(s_t, a_t) on the observation *before* the step and the (clipped) action, with its terms in `info` as
    `reward_<term>`; the terms sum to the reward. Actions must have shape `(act_dim,)` and be finite; they are
    clipped to the action box, as the paper's planner assumes. The environment never terminates; registered
    through `gymnasium.make` it is truncated at the task's horizon. As in gymnasium's MuJoCo environments,
    `model`, `data` and `set_state(qpos, qvel)` give direct access to the simulation.

    `task_options` pick the task's variant (`variant='paper'`) and go to its constructor (e.g. the hopper's height
    mode).

    Rendering works on a machine without a display too: an instance's `metadata["render_modes"]` are the modes
    that can work here (no 'human' without a display), the offscreen ones render through EGL or OSMesa
    (`mbrl_mujoco.rendering`), and a mode that cannot work is a RuntimeError saying why, never an abort.
    """

    metadata = {"render_modes": _RENDER_MODES}

    def __init__(
        self,
        task: str | Task,
        *,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        **task_options,
    ):
        rendering.check_render_mode(render_mode)
        self.task = get_task(task, **task_options) if isinstance(task, str) else task
        # MujocoEnv checks render_fps against its dt, so it is set per instance before MujocoEnv.__init__; the
        # render modes are those this machine can serve (gymnasium's check_env tries each one).
        self.metadata = {"render_modes": rendering.available_modes(tuple(_RENDER_MODES)),
                         "render_fps": int(np.round(1.0 / self.task.dt))}
        super().__init__(
            str(self.task.xml_path),
            self.task.frame_skip,
            observation_space=Box(-np.inf, np.inf, shape=(self.task.obs_dim,), dtype=np.float64),
            render_mode=render_mode,
            width=width,
            height=height,
        )
        self._low, self._high = self.task.act_low, self.task.act_high
        self._obs = self._observe()

    def _observe(self) -> np.ndarray:
        return self.task.observation(self.data.qpos, self.data.qvel, self.data.sensordata).astype(np.float64)

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (self.task.act_dim,):
            raise ValueError(f"action must have shape ({self.task.act_dim},) for {self.task.name}, got {action.shape}")
        if not np.isfinite(action).all():
            raise ValueError(f"action must be finite, got {action}")
        action = np.clip(action, self._low, self._high)

        terms = self.task.reward_terms(torch.from_numpy(self._obs), torch.from_numpy(action))
        info = {f"reward_{name}": float(value) for name, value in terms.items()}
        reward = float(sum(info.values()))

        self.do_simulation(action, self.frame_skip)
        if self.task.post_step is not None:
            self.task.post_step(self.data.qpos, self.data.qvel, self.dt)
        self._obs = self._observe()
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), reward, False, False, info

    def reset_model(self) -> np.ndarray:
        qpos, qvel = self.task.reset_state(self.np_random)
        self.set_state(qpos, qvel)
        return self._obs.copy()

    def set_state(self, qpos, qvel) -> None:
        """Set qpos `(nq,)` and qvel `(nv,)`, recompute the derived quantities, and observe the new state."""
        super().set_state(np.asarray(qpos, dtype=np.float64), np.asarray(qvel, dtype=np.float64))
        self._obs = self._observe()


def register_all() -> None:
    """Register every task with gymnasium, as `task.gym_id`; idempotent. A task module that fails to import is
    skipped with a warning, so that one broken task cannot break `import mbrl_mujoco`."""
    for name in TASK_NAMES:
        for variant in task_variants(name):
            try:
                cls = task_class(name, variant)
            except Exception as err:  # noqa: BLE001
                warnings.warn(f"gymnasium environment for task {name!r} ({variant}) not registered: {err!r}",
                              stacklevel=2)
                continue
            if cls.gym_id not in gymnasium.registry:
                gymnasium.register(
                    id=cls.gym_id,
                    entry_point="mbrl_mujoco.gym_envs:TaskEnv",
                    kwargs={"task": name, "variant": variant},
                    max_episode_steps=cls.horizon,
                )
