"""mbrl-mujoco: which dynamics model should I trust? The 'Which Model to Trust' benchmark, natively on MuJoCo."""

__version__ = "0.1.0"

from mbrl_mujoco import gym_envs as _gym_envs  # noqa: E402  registers the gymnasium ids on import

_gym_envs.register_all()
