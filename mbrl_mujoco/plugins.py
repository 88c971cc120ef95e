"""Plugins: a class named by a built-in registry entry, an installed entry point of a group, or `module:Class`.

Models (`mbrl_mujoco.models`) and planners (`mbrl_mujoco.planners`) are found this way. Entry points are read
when asked, never at import, and a plugin that cannot be loaded costs only itself: the error names it.
"""

from __future__ import annotations

from importlib import import_module, metadata
from typing import Mapping, Sequence


def entry_points(group: str) -> dict[str, str]:
    """The installed entry points of `group`, name → "module:Class"."""
    return {ep.name: ep.value for ep in metadata.entry_points(group=group)}


def names(built_in: Mapping[str, object], group: str) -> tuple[str, ...]:
    """Every registered name: the built-in ones, then the installed plugins."""
    return tuple(dict.fromkeys([*built_in, *entry_points(group)]))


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
    module, _, attr = target.partition(":")
    try:
        cls = getattr(import_module(module), attr)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"{what} {name!r} ({target}) cannot be loaded: {err}") from None
    if not (isinstance(cls, type) and issubclass(cls, base)):
        package = base.__module__.rpartition(".")[0] or base.__module__
        raise ValueError(f"{what} {name!r} ({target}) is not a subclass of {package}.{base.__qualname__}")
    return cls
