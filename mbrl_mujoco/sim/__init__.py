"""Simulator backends behind one batched interface: mujoco (default) and pybullet (cross-check)."""

from __future__ import annotations

from mbrl_mujoco.sim.base import BatchedSim
from mbrl_mujoco.sim.mujoco_sim import MujocoSim
from mbrl_mujoco.sim.pybullet_sim import PybulletSim  # pybullet itself is imported only when a PybulletSim is built
from mbrl_mujoco.names import BACKENDS
from mbrl_mujoco.tasks import Task

SIMULATORS: dict[str, type[BatchedSim]] = {"mujoco": MujocoSim, "pybullet": PybulletSim}
"""Backend -> its class, in the order of `names.BACKENDS`."""


def make_sim(task: Task, n_copies: int, backend: str = "mujoco") -> BatchedSim:
    """`n_copies` copies of `task` simulated by `backend` (one of BACKENDS)."""
    if backend not in SIMULATORS:
        raise ValueError(f"unknown backend {backend!r}; valid backends: {', '.join(BACKENDS)}")
    return SIMULATORS[backend](task, n_copies)


__all__ = ["BACKENDS", "SIMULATORS", "BatchedSim", "make_sim"]
