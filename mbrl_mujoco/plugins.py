"""Plugins: a class named by a built-in registry entry, an installed entry point of a group, or `module:Class`.

Models (`mbrl_mujoco.models`), planners (`mbrl_mujoco.planners`) and tasks (`mbrl_mujoco.tasks`) are found this
way. Entry points are read when first asked, never at import, then kept for the process (reading them scans every
installed distribution: a table of a plugin's runs asks once per row), and a plugin that cannot be loaded costs
only itself: the error names it.
"""

from __future__ import annotations

import functools
import os
import sys
from importlib import import_module, metadata
from importlib.util import find_spec
from types import MappingProxyType
from typing import Mapping, Sequence


@functools.cache
def entry_points(group: str) -> Mapping[str, str]:
    """The installed entry points of `group`, name → "module:Class", as this process first read them
    (`entry_points.cache_clear()` reads them anew)."""
    return MappingProxyType({ep.name: ep.value for ep in metadata.entry_points(group=group)})


def names(built_in: Mapping[str, object], group: str) -> tuple[str, ...]:
    """Every registered name: the built-in ones, then the installed plugins."""
    return tuple(dict.fromkeys([*built_in, *entry_points(group)]))


def import_target(target: str, *, label: str) -> object:
    """The object named by `target`, "module:attribute" with an absolute dotted module name; ValueError starting
    with `label` (what names it, e.g. "model 'x' (mypkg:X)") when it is not of that form or cannot be imported.

    The module is found as `python -m` finds it: a module that no folder of `sys.path` holds is looked for in the
    current folder too, so `mbrl-mujoco run --model mypkg.ridge:Ridge` works from the folder holding `mypkg/`
    without installing it or setting PYTHONPATH. The folder then stays on `sys.path`, where the bench's worker
    processes (spawned, they start with this process's `sys.path`) and the module's own later imports find it too.
    """
    module, colon, attr = target.partition(":")
    if not colon or not attr.isidentifier() or not all(part.isidentifier() for part in module.split(".")):
        raise ValueError(f"{label} is not module:Class; give an absolute dotted module name and a name in it, e.g. "
                         f"mypkg.ridge:Ridge (a relative name such as .ridge:Ridge has no package to be relative to)")
    top = module.split(".")[0]
    if top not in sys.modules and find_spec(top) is None and os.getcwd() not in sys.path:
        sys.path.append(os.getcwd())
    try:
        return getattr(import_module(module), attr)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"{label} cannot be loaded: {err}") from None


def load(name: str, *, built_in: Mapping[str, type | str], group: str, base: type, what: str,
         listed: Sequence[str] = ()) -> type:
    """The class registered as `name` (a class, or "module:Class", in `built_in`; else an entry point of `group`),
    or `module:Class` itself, a subclass of `base` (named by its package, where users import it from); ValueError
    naming what is valid (`listed` beside the built-in names, for a registry kept elsewhere), or the plugin that
    failed."""
    target = built_in.get(name) or entry_points(group).get(name) or (name if ":" in name else None)
    if target is None:
        valid = dict.fromkeys([*listed, *names(built_in, group)])
        raise ValueError(f"unknown {what} {name!r}; valid {what}s: {', '.join(valid)}, or module:Class")
    if isinstance(target, type):
        return target
    cls = import_target(target, label=f"{what} {name!r} ({target})")
    if not (isinstance(cls, type) and issubclass(cls, base)):
        package = base.__module__.rpartition(".")[0] or base.__module__
        raise ValueError(f"{what} {name!r} ({target}) is not a subclass of {package}.{base.__qualname__}")
    return cls
