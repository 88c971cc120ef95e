"""Half cheetah: make a planar two-legged runner go forward fast (gymnasium's HalfCheetah-v5 on MuJoCo)."""

from __future__ import annotations

import numpy as np
import torch

from mbrl_mujoco.tasks.base import Task

_LEG_JOINTS = ("bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot")


class HalfCheetah(Task):
    """A planar runner (`half_cheetah.xml`): torso with head, back and front legs of thigh, shin and foot each, the
    physics of gymnasium's HalfCheetah-v5.

    The root has three joints in the x-z plane (rootx, rootz slide; rooty hinges); the six leg hinges are springs
    (stiffness 60–240) with damping, driven by motors of gears 120, 90, 60 (back) and 120, 60, 30 (front). The total
    mass is 14 kg. Euler at 10 ms, 5 physics steps per control step.

    ## Observation (17): qpos without rootx, then qvel, as HalfCheetah-v5

    | index | name          | meaning                                                | unit  |
    | ----- | ------------- | ------------------------------------------------------ | ----- |
    | 0     | `z`           | torso height change from its start at 0.7 m (rootz)    | m     |
    | 1     | `pitch`       | torso angle (rooty)                                    | rad   |
    | 2     | `bthigh`      | back thigh angle                                       | rad   |
    | 3     | `bshin`       | back shin angle                                        | rad   |
    | 4     | `bfoot`       | back foot angle                                        | rad   |
    | 5     | `fthigh`      | front thigh angle                                      | rad   |
    | 6     | `fshin`       | front shin angle                                       | rad   |
    | 7     | `ffoot`       | front foot angle                                       | rad   |
    | 8     | `vx`          | forward velocity ẋ of the torso (rootx)                | m/s   |
    | 9     | `vz`          | vertical velocity ż of the torso (rootz)               | m/s   |
    | 10    | `pitch_dot`   | torso angular velocity                                 | rad/s |
    | 11–16 | `<joint>_dot` | angular velocities of the six leg joints, in the order above | rad/s |

    ## Action (6)

    | index | name     | meaning                      | box     | unit         |
    | ----- | -------- | ---------------------------- | ------- | ------------ |
    | 0     | `bthigh` | back thigh motor (× 120)     | [−1, 1] | N·m per unit |
    | 1     | `bshin`  | back shin motor (× 90)       | [−1, 1] | N·m per unit |
    | 2     | `bfoot`  | back foot motor (× 60)       | [−1, 1] | N·m per unit |
    | 3     | `fthigh` | front thigh motor (× 120)    | [−1, 1] | N·m per unit |
    | 4     | `fshin`  | front shin motor (× 60)      | [−1, 1] | N·m per unit |
    | 5     | `ffoot`  | front foot motor (× 30)      | [−1, 1] | N·m per unit |

    ## Reward (the paper's Table 3)

    r(s, a) = ẋ − 0.1‖a‖², with ẋ the observation's `vx` (as the authors' code read it; HalfCheetah-v5's own reward
    uses the position difference over the control step, which the observation does not contain). Terms:
    `forward` = ẋ, `ctrl` = −0.1‖a‖².

    ## Reset (HalfCheetah-v5's)

    qpos = initial pose + U(−0.1, 0.1) per coordinate, qvel = 0.1 · N(0, 1) per coordinate, drawn in
    HalfCheetah-v5's order, so the same generator state gives the same start as
    `gymnasium.make("HalfCheetah-v5").reset(seed=...)`.

    ## Notes

    - Under random actions the dynamics are chaotic: two trajectories from the same state whose models differ by
      one rounding error in the masses (1e-16) part by a factor of about ten every ten control steps, and are
      unrelated after 200. Our model equals HalfCheetah-v5's to about 1e-16 (it writes gymnasium's deprecated
      `settotalmass="14"` as the equivalent density), so the tests compare it with gymnasium step by step from
      gymnasium's state rather than along one free-running 200-step trajectory.
    """

    name = "half_cheetah"
    xml_file = "half_cheetah.xml"
    gym_id = "mbrl_mujoco/HalfCheetah-v0"
    obs_names = (
        "z", "pitch", *_LEG_JOINTS,
        "vx", "vz", "pitch_dot", *(f"{j}_dot" for j in _LEG_JOINTS),
    )  # fmt: skip
    frame_skip = 5
    horizon = 500
    episodes = 100
    reward_formula = "ẋ - 0.1‖a‖²"

    reset_qpos_noise = 0.1
    """Half-width of the uniform reset noise on every qpos coordinate."""
    reset_qvel_noise = 0.1
    """Standard deviation of the Gaussian reset noise on every qvel coordinate."""

    def __init__(self):
        m = self.model
        observed = ["rootz", "rooty", *_LEG_JOINTS]
        self._obs_qpos = np.array([int(m.joint(j).qposadr[0]) for j in observed])
        self._obs_qvel = np.array([int(m.joint(j).dofadr[0]) for j in ["rootx", *observed]])

    def observation(self, qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray) -> np.ndarray:
        return np.concatenate([qpos[..., self._obs_qpos], qvel[..., self._obs_qvel]], axis=-1)

    def reset_state(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        m = self.model
        qpos = m.qpos0 + rng.uniform(low=-self.reset_qpos_noise, high=self.reset_qpos_noise, size=m.nq)
        qvel = self.reset_qvel_noise * rng.standard_normal(m.nv)
        return qpos, qvel

    def reward_terms(self, obs: torch.Tensor, act: torch.Tensor) -> dict[str, torch.Tensor]:
        return {
            "forward": obs[..., self.obs.vx],
            "ctrl": -0.1 * (act**2).sum(-1),
        }
