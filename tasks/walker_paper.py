"""What pybullet-gym's planar walkers share (`WalkerBase`), as the paper variants of the hopper and half-cheetah
rebuild it: every joint reset uniformly, the observation qpos[1:] and qvel of the joints as PyBullet reads them, and
MuJoCo's contacts made to push a foot out of the floor as Bullet's contact ERP 0.9 does."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from mbrl_mujoco.tasks.base import Task


CONTACTS = ("erp", "stiff")
"""The MuJoCo contact laws of the paper walkers: `erp` (default) pushes a foot that starts inside the floor out as
pybullet-gym's contact ERP 0.9 does; `stiff` is the earlier law, critically damped over two timesteps."""

LAUNCH_ERP = 0.6
"""The fraction of a penetration depth d that MuJoCo's `erp` contacts turn into a separating speed in one physics
step h: stiffness LAUNCH_ERP / h² and damping 1 / h (solref's direct form: an inelastic contact), impedance
0.99-0.9999. Bullet's own ERP is 0.9, but its 5 solver iterations and sub-steps deliver less, and MuJoCo's soft
contacts let a landing foot sink deeper: 0.6 is fitted on the hopper to pybullet-gym's world's random-episode
returns (mean, median, spread and tail) and launch speeds (benchmarks/walkers_world.py); 0.75 matches the launch
speeds alone better but throws the hopper too high on later landings."""


class PaperWalker(Task):
    """A planar walker of pybullet-gym on MuJoCo: `joints` in pybullet-gym's order, the three root joints first."""

    joints: ClassVar[tuple[str, ...]]
    faithful_backend = "pybullet"
    reset_noise: ClassVar[float] = 0.1
    """Half-width of the uniform reset of every joint position, the root's included (`walker_base.py:17`)."""
    max_obs_speed: ClassVar[float | None] = None
    """Observed velocities are clipped to ±this where the robot does so (the hopper, `hopper.py:24`)."""

    def __init__(self, contacts: str = "erp"):
        if contacts not in CONTACTS:
            raise ValueError(f"unknown contacts {contacts!r}; valid: {', '.join(CONTACTS)}")
        self.contacts = contacts
        m = self.model
        if contacts == "erp":
            h = m.opt.timestep
            m.geom_solref[:] = (-LAUNCH_ERP / h**2, -1.0 / h)
            m.geom_solimp[:, :3] = (0.99, 0.9999, 0.001)
        self._qpos = np.array([int(m.joint(j).qposadr[0]) for j in self.joints])
        self._qvel = np.array([int(m.joint(j).dofadr[0]) for j in self.joints])

    def observation(self, qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray) -> np.ndarray:
        speeds = qvel[..., self._qvel]
        if self.max_obs_speed is not None:
            speeds = np.clip(speeds, -self.max_obs_speed, self.max_obs_speed)
        return np.concatenate([qpos[..., self._qpos[1:]], speeds], axis=-1)

    def reset_state(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        m = self.model
        qpos = m.qpos0.copy()
        qpos[self._qpos] += rng.uniform(low=-self.reset_noise, high=self.reset_noise, size=len(self.joints))
        return qpos, np.zeros(m.nv)
