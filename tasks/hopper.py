"""Hopper: make a one-legged planar robot hop forward (gymnasium's Hopper-v5 on MuJoCo)."""

from __future__ import annotations

import numpy as np
import torch

from mbrl_mujoco.tasks.base import Task

# The reference height h is measured from, per named variant (DESIGN §3).
HEIGHT_REFS: dict[str, float] = {
    "relative": 1.25,  # the torso's standing height (rootz's reference in hopper.xml): h = 0 while standing
    "mbbl": 1.3,  # MBBL's hopper reward, −3(z − 1.3)²
    "literal": 0.0,  # observation 0 as-is, as the authors' code read pybullet-gym's hopper
}


class Hopper(Task):
    """A planar one-legged robot (`hopper.xml`): torso, thigh, leg and foot, the physics of gymnasium's Hopper-v5.

    The root has three joints in the x-z plane (rootx, rootz slide; rooty hinges); thigh, leg and foot hinges are
    driven by motors of gear 200 through damping 1 and armature 1. RK4 at 2 ms, 4 physics steps per control step.

    ## Observation (11): qpos without rootx, then qvel clipped to ±10, as Hopper-v5

    | index | name         | meaning                                                  | unit  |
    | ----- | ------------ | -------------------------------------------------------- | ----- |
    | 0     | `height`     | torso height z (rootz; 1.25 when standing)               | m     |
    | 1     | `pitch`      | torso angle (rooty; 0 upright)                           | rad   |
    | 2     | `thigh`      | thigh joint angle, in [−150°, 0]                         | rad   |
    | 3     | `leg`        | leg (knee) joint angle, in [−150°, 0]                    | rad   |
    | 4     | `foot`       | foot joint angle, in [−45°, 45°]                         | rad   |
    | 5     | `vx`         | forward velocity ẋ of the torso (rootx)                  | m/s   |
    | 6     | `vz`         | vertical velocity ż of the torso (rootz)                 | m/s   |
    | 7     | `pitch_dot`  | torso angular velocity                                   | rad/s |
    | 8     | `thigh_dot`  | thigh joint angular velocity                             | rad/s |
    | 9     | `leg_dot`    | leg joint angular velocity                               | rad/s |
    | 10    | `foot_dot`   | foot joint angular velocity                              | rad/s |

    Entries 5–10 are clipped to [−10, 10], as Hopper-v5 clips its observed velocities (the state is not clipped).

    ## Action (3)

    | index | name    | meaning                        | box     | unit         |
    | ----- | ------- | ------------------------------ | ------- | ------------ |
    | 0     | `thigh` | thigh motor control (× 200)    | [−1, 1] | N·m per unit |
    | 1     | `leg`   | leg motor control (× 200)      | [−1, 1] | N·m per unit |
    | 2     | `foot`  | foot motor control (× 200)     | [−1, 1] | N·m per unit |

    ## Reward (the paper's Table 3)

    r(s, a) = ẋ − 0.1‖a‖² − 3h² + 1, with ẋ the observation's `vx` (as the authors' code read it; Hopper-v5's own
    reward uses the position difference over the control step, which the observation does not contain) and
    h = z − z_ref for the torso height z (observation 0). `height_mode` picks z_ref:

    | `height_mode`        | h          | why                                                                      |
    | -------------------- | ---------- | ------------------------------------------------------------------------ |
    | `"relative"` default | z − 1.25   | height above standing: h = 0 standing, as the authors' PyBullet run saw  |
    | `"mbbl"`             | z − 1.3    | MBBL's hopper reward −3(z − 1.3)²                                        |
    | `"literal"`          | z          | observation 0 as the authors' code literally read it                     |

    The authors read observation 0 of pybullet-gym's hopper, whose slide joint most likely starts at 0 there
    (PyBullet ignores MJCF's `ref`), so their h was the height change from standing. On MuJoCo observation 0 is
    the absolute height, and the literal reading costs about −3·1.25² ≈ −4.7 per step while standing, which rewards
    falling over. Terms: `forward` = ẋ, `ctrl` = −0.1‖a‖², `height` = −3h², `alive` = 1. No early termination.

    ## Reset (Hopper-v5's)

    qpos = standing pose + U(−0.005, 0.005) per coordinate, qvel ~ U(−0.005, 0.005), drawn in Hopper-v5's order, so
    the same generator state gives the same start as `gymnasium.make("Hopper-v5").reset(seed=...)`.
    """

    name = "hopper"
    xml_file = "hopper.xml"
    gym_id = "mbrl_mujoco/Hopper-v0"
    obs_names = (
        "height", "pitch", "thigh", "leg", "foot",
        "vx", "vz", "pitch_dot", "thigh_dot", "leg_dot", "foot_dot",
    )  # fmt: skip
    frame_skip = 4
    horizon = 500
    episodes = 100
    reward_formula = "ẋ - 0.1‖a‖² - 3h² + 1, h = z - 1.25"

    reset_noise = 5e-3
    """Half-width of the uniform reset noise on every qpos and qvel coordinate."""
    max_obs_speed = 10.0
    """Observed velocities are clipped to ±this, as Hopper-v5 does."""

    def __init__(self, height_mode: str = "relative"):
        if height_mode not in HEIGHT_REFS:
            raise ValueError(f"unknown height_mode {height_mode!r}; valid: {', '.join(HEIGHT_REFS)}")
        self.height_mode = height_mode
        self.height_ref = HEIGHT_REFS[height_mode]
        self.reward_formula = f"ẋ - 0.1‖a‖² - 3h² + 1, h = {_height_text(self.height_ref)}"
        m = self.model
        observed = ["rootz", "rooty", "thigh", "leg", "foot"]
        self._obs_qpos = np.array([int(m.joint(j).qposadr[0]) for j in observed])
        self._obs_qvel = np.array([int(m.joint(j).dofadr[0]) for j in ["rootx", *observed]])

    def observation(self, qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray) -> np.ndarray:
        speeds = np.clip(qvel[..., self._obs_qvel], -self.max_obs_speed, self.max_obs_speed)
        return np.concatenate([qpos[..., self._obs_qpos], speeds], axis=-1)

    def reset_state(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        m = self.model
        qpos = m.qpos0 + rng.uniform(low=-self.reset_noise, high=self.reset_noise, size=m.nq)
        qvel = rng.uniform(low=-self.reset_noise, high=self.reset_noise, size=m.nv)
        return qpos, qvel

    def reward_terms(self, obs: torch.Tensor, act: torch.Tensor) -> dict[str, torch.Tensor]:
        h = obs[..., self.obs.height] - self.height_ref
        return {
            "forward": obs[..., self.obs.vx],
            "ctrl": -0.1 * (act**2).sum(-1),
            "height": -3.0 * h**2,
            "alive": torch.ones_like(h),
        }

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, height_mode={self.height_mode!r})"


def _height_text(ref: float) -> str:
    return f"z - {ref:g}" if ref else "z"
