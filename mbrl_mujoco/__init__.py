"""mbrl-mujoco: which dynamics model should I trust? The 'Which Model to Trust' benchmark, natively on MuJoCo."""

__version__ = "0.1.0"

from pathlib import Path as _Path

# In a source checkout, `tasks/` and `viz/` sit beside this folder and are installed as mbrl_mujoco.tasks and
# mbrl_mujoco.viz. Run from the checkout after a plain `pip install .`, this folder shadows the installed package,
# so its subpackages are looked up beside it too.
_root = _Path(__file__).resolve().parent.parent
if not (_root / "mbrl_mujoco" / "tasks").exists() and (_root / "tasks" / "__init__.py").is_file():
    __path__.append(str(_root))

from mbrl_mujoco import gym_envs as _gym_envs  # noqa: E402  registers the gymnasium ids on import

_gym_envs.register_all()
