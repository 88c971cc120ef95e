"""Point mass: push a ball on a plane to the origin and stop it there (a task plugin of mbrl-mujoco)."""

from __future__ import annotations

import numpy as np
import torch

from mbrl_mujoco.tasks import Task


class PointMass(Task):
    """A 1 kg ball on a plane under two force motors and viscous damping (`point_mass.xml`); linear dynamics.

    ## Observation (4)

    | index | name    | meaning             | unit |
    | ----- | ------- | ------------------- | ---- |
    | 0     | `x`     | position along x    | m    |
    | 1     | `y`     | position along y    | m    |
    | 2     | `x_dot` | velocity along x    | m/s  |
    | 3     | `y_dot` | velocity along y    | m/s  |

    ## Action (2)

    | index | name | meaning         | box     | unit |
    | ----- | ---- | --------------- | ------- | ---- |
    | 0     | `x`  | force along x   | [−1, 1] | N    |
    | 1     | `y`  | force along y   | [−1, 1] | N    |

    ## Reward

    r(s, a) = −(x² + y²) − 0.01 ‖a‖². Terms: `distance` = −(x² + y²), `ctrl` = −0.01 ‖a‖².

    ## Reset

    (x, y) ~ U(−1, 1)², at rest.
    """

    name = "point_mass"
    xml_file = "point_mass.xml"  # found beside this module, so it must ship with the package (pyproject)
    obs_names = ("x", "y", "x_dot", "y_dot")
    frame_skip = 5
    horizon = 50
    episodes = 10
    reward_formula = "-(x² + y²) - 0.01 ‖a‖²"
    model_width = (2, 32)  # the NN models' (layers, width) on this task in the paper profile

    def __init__(self):
        # Addresses looked up once, so that observing is plain indexing.
        joints = [self.model.joint(name) for name in ("x", "y")]
        self._qpos = np.array([int(j.qposadr[0]) for j in joints])
        self._qvel = np.array([int(j.dofadr[0]) for j in joints])

    def observation(self, qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray) -> np.ndarray:
        return np.concatenate([qpos[..., self._qpos], qvel[..., self._qvel]], axis=-1)

    def reset_state(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        qpos = np.zeros(self.model.nq)
        qpos[self._qpos] = rng.uniform(-1.0, 1.0, size=2)
        return qpos, np.zeros(self.model.nv)

    def reward_terms(self, obs: torch.Tensor, act: torch.Tensor) -> dict[str, torch.Tensor]:
        return {
            "distance": -(obs[..., self.obs.x] ** 2 + obs[..., self.obs.y] ** 2),
            "ctrl": -0.01 * (act**2).sum(-1),
        }
