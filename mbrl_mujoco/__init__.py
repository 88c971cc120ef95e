"""mbrl-mujoco: which dynamics model should I trust? The 'Which Model to Trust' benchmark, natively on MuJoCo."""

__version__ = "0.1.0"

import importlib.abc as _abc
import importlib.util as _util
import sys as _sys
from pathlib import Path as _Path

# In a source checkout, `tasks/` and `viz/` sit beside this folder and are installed as mbrl_mujoco.tasks and
# mbrl_mujoco.viz. Run from the checkout after a plain `pip install .`, this folder shadows the installed package,
# so its subpackages are looked up beside it too.
_root = _Path(__file__).resolve().parent.parent
if not (_root / "mbrl_mujoco" / "tasks").exists() and (_root / "tasks" / "__init__.py").is_file():
    __path__.append(str(_root))


def _register_gymnasium_ids() -> None:
    from mbrl_mujoco import gym_envs

    gym_envs.register_all()


class _RegisterAfterGymnasium(_abc.MetaPathFinder):
    """Registers the gymnasium ids as soon as gymnasium itself is imported.

    `import mbrl_mujoco` then `gymnasium.make("mbrl_mujoco/Hopper-v0")` works, as gymnasium plugins promise, while
    `import mbrl_mujoco` alone (and so the command line, `mbrl-mujoco --help`) imports neither gymnasium nor the
    torch and mujoco that the environments need. The finder steps aside on first use: it only wraps the loader
    that the other finders return for gymnasium."""

    def find_spec(self, name, path=None, target=None):
        if name != "gymnasium":
            return None
        _sys.meta_path.remove(self)
        spec = _util.find_spec(name)
        if spec is not None and spec.loader is not None:
            load = spec.loader.exec_module

            def load_then_register(module):
                load(module)
                _register_gymnasium_ids()

            spec.loader.exec_module = load_then_register
        return spec


if "gymnasium" in _sys.modules:
    _register_gymnasium_ids()
else:
    _sys.meta_path.insert(0, _RegisterAfterGymnasium())
