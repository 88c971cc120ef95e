"""The task suite: six MuJoCo tasks with the paper's reward functions, and their registry."""

from __future__ import annotations

from importlib import import_module

from mbrl_mujoco.tasks.base import ObsLayout, Task

# name -> "module:Class"; modules are imported on first use so that one broken task cannot break the others.
_REGISTRY = {
    "pendulum": "pendulum:Pendulum",
    "inverted_pendulum": "inverted_pendulum:InvertedPendulum",
    "inverted_double_pendulum": "inverted_double_pendulum:InvertedDoublePendulum",
    "reacher": "reacher:Reacher",
    "hopper": "hopper:Hopper",
    "half_cheetah": "half_cheetah:HalfCheetah",
}
TASK_NAMES = tuple(_REGISTRY)


def task_class(name: str) -> type[Task]:
    """The class of the task called `name` (one of TASK_NAMES), imported but not built: its class variables
    (horizon, gym_id, ...) without loading the model."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(TASK_NAMES)}")
    module, cls = _REGISTRY[name].split(":")
    return getattr(import_module(f"mbrl_mujoco.tasks.{module}"), cls)


def get_task(name: str, **options) -> Task:
    """The task called `name` (one of TASK_NAMES); `options` go to its constructor (e.g. hopper's height variant)."""
    return task_class(name)(**options)


__all__ = ["TASK_NAMES", "ObsLayout", "Task", "get_task", "task_class"]
