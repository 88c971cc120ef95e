"""Simulator backends behind one batched interface: mujoco (default) and pybullet (cross-check)."""

from __future__ import annotations

from importlib import import_module

from mbrl_mujoco.sim.base import BatchedSim
from mbrl_mujoco.tasks import Task

# name -> "module:Class"; heavy optional engines are imported only when asked for.
_BACKENDS = {
    "mujoco": "mbrl_mujoco.sim.mujoco_sim:MujocoSim",
    "pybullet": "mbrl_mujoco.sim.pybullet_sim:PybulletSim",
}
BACKENDS = tuple(_BACKENDS)


def make_sim(task: Task, n_copies: int, backend: str = "mujoco") -> BatchedSim:
    """`n_copies` copies of `task` simulated by `backend` (one of BACKENDS)."""
    if backend not in _BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; valid backends: {', '.join(BACKENDS)}")
    module, cls = _BACKENDS[backend].split(":")
    return getattr(import_module(module), cls)(task, n_copies)


__all__ = ["BACKENDS", "BatchedSim", "make_sim"]
