"""The task suite: six MuJoCo tasks with the paper's reward functions, each in up to two variants, and their registry.

Variants: `gymnasium` (the layouts and physics of gymnasium's v5 MuJoCo environments and Pendulum-v1, checked
step by step against them) and `paper` (the environment the paper ran: gym 0.17's Pendulum-v0 and pybullet-gym's
ports). A variant is a task option like any other (`task_options.variant`); `gymnasium` is the default.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mbrl_mujoco.tasks.base import ObsLayout, Task


def __getattr__(name: str):
    # The task protocol imports mujoco and torch; the command line reads TASK_NAMES while it parses, so the
    # protocol is imported on first use rather than with the registry.
    if name in ("ObsLayout", "Task"):
        from mbrl_mujoco.tasks import base

        return getattr(base, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

# name -> variant -> "module:Class"; modules are imported on first use so that one broken task cannot break the others.
_REGISTRY = {
    "pendulum": {"gymnasium": "pendulum:Pendulum", "paper": "pendulum:PendulumV0"},
    "inverted_pendulum": {"gymnasium": "inverted_pendulum:InvertedPendulum", "paper": "inverted_pendulum_paper:InvertedPendulumPaper"},
    "inverted_double_pendulum": {"gymnasium": "inverted_double_pendulum:InvertedDoublePendulum", "paper": "inverted_double_pendulum_paper:InvertedDoublePendulumPaper"},
    "reacher": {"gymnasium": "reacher:Reacher", "paper": "reacher_paper:ReacherPaper"},
    "hopper": {"gymnasium": "hopper:Hopper", "paper": "hopper_paper:HopperPaper"},
    "half_cheetah": {"gymnasium": "half_cheetah:HalfCheetah", "paper": "half_cheetah_paper:HalfCheetahPaper"},
}
TASK_NAMES = tuple(_REGISTRY)
DEFAULT_VARIANT = "gymnasium"


ENTRY_POINTS = "mbrl_mujoco.tasks"
"""The entry-point group through which a package adds its own tasks (name = "module:Class"; one variant each)."""


def task_names() -> tuple[str, ...]:
    """Every registered task: the built-in ones (TASK_NAMES), then the installed plugins (read now)."""
    from mbrl_mujoco import plugins

    return plugins.names(_REGISTRY, ENTRY_POINTS)


def _plugin(name: str) -> type[Task]:
    """A task from outside the package: an entry point of ENTRY_POINTS or `module:Class`."""
    from mbrl_mujoco import plugins
    from mbrl_mujoco.tasks.base import Task

    return plugins.load(name, built_in={}, group=ENTRY_POINTS, base=Task, what="task", listed=TASK_NAMES)


def task_variants(name: str) -> tuple[str, ...]:
    """The variants of the task `name` (a built-in one; a plugin task has one, its class's `variant`)."""
    if name not in _REGISTRY:
        return (_plugin(name).variant,)
    return tuple(_REGISTRY[name])


def all_variants() -> list[tuple[str, str]]:
    """Every registered (task, variant) pair, tasks in registry order: what registry-wide tests run over."""
    return [(name, variant) for name, variants in _REGISTRY.items() for variant in variants]


def task_class(name: str, variant: str = DEFAULT_VARIANT) -> type[Task]:
    """The class of the task called `name` (one of TASK_NAMES) in `variant`, imported but not built: its class
    variables (horizon, gym_id, ...) without loading the model."""
    if name not in _REGISTRY:
        cls = _plugin(name)
        if variant not in (cls.variant, DEFAULT_VARIANT):
            raise ValueError(f"unknown variant {variant!r} of task {name!r}; valid variants: {cls.variant}")
        return cls
    variants = task_variants(name)
    if variant not in variants:
        raise ValueError(f"unknown variant {variant!r} of task {name!r}; valid variants: {', '.join(variants)}")
    module, cls = _REGISTRY[name][variant].split(":")
    return getattr(import_module(f"mbrl_mujoco.tasks.{module}"), cls)


def get_task(name: str, variant: str = DEFAULT_VARIANT, **options) -> Task:
    """The task called `name` (one of TASK_NAMES) in `variant`; `options` go to its constructor (e.g. hopper's
    height mode)."""
    return task_class(name, variant)(**options)


__all__ = ["DEFAULT_VARIANT", "ENTRY_POINTS", "TASK_NAMES", "ObsLayout", "Task", "all_variants", "get_task",
           "task_class", "task_names", "task_variants"]
