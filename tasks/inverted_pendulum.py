"""Inverted pendulum: balance a pole on a cart (gymnasium's InvertedPendulum-v5 on our MuJoCo model)."""

from __future__ import annotations

import numpy as np
import torch

from mbrl_mujoco.tasks.base import Task


class InvertedPendulum(Task):
    """Cart-pole balancing, the physics of gymnasium's InvertedPendulum-v5 (`inverted_pendulum.xml`).

    A cart slides on a rail of ±1 m and carries a pole on a hinge limited to ±90°; a motor pushes the cart.
    RK4 at 0.02 s, two physics steps per control step: dt = 0.04 s.

    ## Observation (4), InvertedPendulum-v5's layout (qpos, then qvel)

    | index | name        | meaning                                  | unit  |
    | ----- | ----------- | ---------------------------------------- | ----- |
    | 0     | `x`         | cart position on the rail                | m     |
    | 1     | `theta`     | pole angle from upright                  | rad   |
    | 2     | `x_dot`     | cart velocity                            | m/s   |
    | 3     | `theta_dot` | pole angular velocity                    | rad/s |

    ## Action (1)

    | index | name    | meaning                                     | box     | unit        |
    | ----- | ------- | ------------------------------------------- | ------- | ----------- |
    | 0     | `slide` | motor command on the slider (force = 100 a) | [−3, 3] | (100 N)     |

    ## Reward (the paper's Table 3)

    r(s, a) = −θ², one term, `angle`. Unlike InvertedPendulum-v5 (reward 1 per step, termination at |θ| > 0.2),
    the episode never ends early: it runs its 100 steps.

    ## Reset

    qpos and qvel each U(−0.01, 0.01) per coordinate around zero, drawn in InvertedPendulum-v5's order
    (positions, then velocities), so the same generator state gives the same start in both.

    ## Notes

    The observation uses qpos and qvel only, so MuJoCo's stale derived quantities after `mj_step` do not arise.
    """

    name = "inverted_pendulum"
    xml_file = "inverted_pendulum.xml"
    gym_id = "mbrl_mujoco/InvertedPendulum-v0"
    obs_names = ("x", "theta", "x_dot", "theta_dot")
    frame_skip = 2
    horizon = 100
    episodes = 35
    reward_formula = "-θ²"

    reset_noise = 0.01
    """Half-width of InvertedPendulum-v5's uniform reset noise."""

    def __init__(self):
        slider, hinge = self.model.joint("slider"), self.model.joint("hinge")
        self._qpos = np.array([slider.qposadr[0], hinge.qposadr[0]])
        self._qvel = np.array([slider.dofadr[0], hinge.dofadr[0]])

    def observation(self, qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray) -> np.ndarray:
        return np.concatenate([qpos[..., self._qpos], qvel[..., self._qvel]], axis=-1)

    def reset_state(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        qpos = self.model.qpos0 + rng.uniform(-self.reset_noise, self.reset_noise, size=self.model.nq)
        qvel = rng.uniform(-self.reset_noise, self.reset_noise, size=self.model.nv)
        return qpos, qvel

    def reward_terms(self, obs: torch.Tensor, act: torch.Tensor) -> dict[str, torch.Tensor]:
        return {"angle": -obs[..., self.obs.theta] ** 2}
