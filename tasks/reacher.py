"""Reacher: bring a two-link arm's fingertip to a random target on a table (gymnasium's Reacher-v5 on MuJoCo)."""

from __future__ import annotations

import numpy as np
import torch

from mbrl_mujoco.tasks.base import Task


class PlanarArm:
    """The kinematics both reacher models share: a shoulder and an elbow hinge about z, each at its body's origin,
    each child body at a fixed vector in its parent's frame, and a target on two slide joints whose positions shift
    it by qpos minus their reference. Vectors and addresses are read from the model once (`_read_arm`)."""

    def _read_arm(self, m) -> None:
        arm = [m.joint("shoulder"), m.joint("elbow")]
        target = [m.joint("target_x"), m.joint("target_y")]
        self._arm_qpos = np.array([int(j.qposadr[0]) for j in arm])
        self._arm_qvel = np.array([int(j.dofadr[0]) for j in arm])
        self._target_qpos = np.array([int(j.qposadr[0]) for j in target])
        self._target_qvel = np.array([int(j.dofadr[0]) for j in target])
        self._shoulder_xy = m.body("upper_arm").pos[:2].copy()
        self._upper_arm_xy = m.body("forearm").pos[:2].copy()
        self._forearm_xy = m.body("fingertip").pos[:2].copy()
        self._target_offset = m.body("target").pos[:2] - m.qpos0[self._target_qpos]

    def fingertip_xy(self, qpos: np.ndarray) -> np.ndarray:
        """World (x, y) of the fingertip, `[..., 2]` from `qpos [..., nq]`."""
        q0 = qpos[..., self._arm_qpos[0]]
        q01 = q0 + qpos[..., self._arm_qpos[1]]
        return self._shoulder_xy + rotate(q0, self._upper_arm_xy) + rotate(q01, self._forearm_xy)

    def target_xy(self, qpos: np.ndarray) -> np.ndarray:
        """World (x, y) of the target, `[..., 2]` from `qpos [..., nq]`."""
        return self._target_offset + qpos[..., self._target_qpos]


class Reacher(PlanarArm, Task):
    """A planar two-link arm on a table (`reacher.xml`), the physics of gymnasium's Reacher-v5.

    The shoulder hinge turns freely; the elbow is limited to ±3 rad. Both are driven by motors of gear 200 through
    damping 1 and armature 1. The target sits on two slide joints whose positions are its world x, y. The arm
    moves in the horizontal plane, so gravity does no work. RK4 at 10 ms, 2 physics steps per control step.

    ## Observation (10), the layout of Reacher-v5 (not pybullet-gym's 9)

    | index | name           | meaning                                               | unit  |
    | ----- | -------------- | ----------------------------------------------------- | ----- |
    | 0     | `cos_shoulder` | cos of the shoulder angle q0                          | –     |
    | 1     | `cos_elbow`    | cos of the elbow angle q1 (relative to the upper arm) | –     |
    | 2     | `sin_shoulder` | sin q0                                                | –     |
    | 3     | `sin_elbow`    | sin q1                                                | –     |
    | 4     | `target_x`     | target x in the world                                 | m     |
    | 5     | `target_y`     | target y in the world                                 | m     |
    | 6     | `shoulder_dot` | shoulder angular velocity q̇0                          | rad/s |
    | 7     | `elbow_dot`    | elbow angular velocity q̇1                             | rad/s |
    | 8     | `tip_dx`       | fingertip x − target x                                | m     |
    | 9     | `tip_dy`       | fingertip y − target y                                | m     |

    ## Action (2)

    | index | name       | meaning                          | box     | unit          |
    | ----- | ---------- | -------------------------------- | ------- | ------------- |
    | 0     | `shoulder` | shoulder motor control (× 200)   | [−1, 1] | N·m per unit  |
    | 1     | `elbow`    | elbow motor control (× 200)      | [−1, 1] | N·m per unit  |

    ## Reward (the paper's Table 3)

    r(s, a) = −‖fingertip − target‖ − ‖a‖², the distance taken from the observation's last two entries, so it is
    computable from a predicted observation. Terms: `dist` = −‖(tip_dx, tip_dy)‖, `ctrl` = −‖a‖². (Reacher-v5's
    own reward has the same form with weights 1 and 1.)

    ## Reset (Reacher-v5's)

    Arm angles q0, q1 ~ U(−0.1, 0.1) about 0 and arm velocities ~ U(−0.005, 0.005); the target uniform in the disc
    of radius 0.2 about the shoulder (rejection sampling from the square [−0.2, 0.2]²) and at rest. The draws are
    made in Reacher-v5's order (uniform over all four qpos, the target loop, uniform over all four qvel), so the
    same generator state gives the same start as `gymnasium.make("Reacher-v5").reset(seed=...)`.

    ## Notes

    - The fingertip is computed from qpos with the arm's planar kinematics (link vectors read from the model once:
      shoulder → elbow 0.1 m, elbow → fingertip 0.11 m), so the observation is a function of the state it
      describes. Reacher-v5 instead reads `data.xpos` right after `mj_step`, which under RK4 holds the kinematics
      of the integrator's last intermediate stage, not of the new state: its `fingertip − target` lags ours by up
      to about 4 mm under random full-torque actions (entries 0–7 agree to the last bit). MuJoCo's sensors would be
      worse still: they are evaluated at the start of the last physics step, one whole 10 ms step stale (up to
      about 4 cm), which is why this model declares none.
    """

    name = "reacher"
    xml_file = "reacher.xml"
    gym_id = "mbrl_mujoco/Reacher-v0"
    obs_names = (
        "cos_shoulder", "cos_elbow", "sin_shoulder", "sin_elbow", "target_x", "target_y",
        "shoulder_dot", "elbow_dot", "tip_dx", "tip_dy",
    )  # fmt: skip
    frame_skip = 2
    horizon = 50
    episodes = 50
    reward_formula = "-‖fingertip - target‖ - ‖a‖²"

    target_radius = 0.2
    """The target is drawn uniformly in the disc of this radius about the shoulder (m)."""
    arm_qpos_noise = 0.1
    """Half-width of the uniform reset noise on the arm angles (rad)."""
    arm_qvel_noise = 0.005
    """Half-width of the uniform reset noise on the arm velocities (rad/s)."""

    def __init__(self):
        self._read_arm(self.model)

    def observation(self, qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray) -> np.ndarray:
        q = qpos[..., self._arm_qpos]
        return np.concatenate(
            [
                np.cos(q),
                np.sin(q),
                qpos[..., self._target_qpos],
                qvel[..., self._arm_qvel],
                self.fingertip_xy(qpos) - self.target_xy(qpos),
            ],
            axis=-1,
        )

    def reset_state(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        m = self.model
        qpos = m.qpos0 + rng.uniform(low=-self.arm_qpos_noise, high=self.arm_qpos_noise, size=m.nq)
        while True:  # rejection sampling, as Reacher-v5 does, so that the same generator gives the same target
            target = rng.uniform(low=-self.target_radius, high=self.target_radius, size=2)
            if np.linalg.norm(target) < self.target_radius:
                break
        qpos[self._target_qpos] = target
        qvel = rng.uniform(low=-self.arm_qvel_noise, high=self.arm_qvel_noise, size=m.nv)
        qvel[self._target_qvel] = 0.0
        return qpos, qvel

    def reward_terms(self, obs: torch.Tensor, act: torch.Tensor) -> dict[str, torch.Tensor]:
        return {
            "dist": -torch.hypot(obs[..., self.obs.tip_dx], obs[..., self.obs.tip_dy]),
            "ctrl": -(act**2).sum(-1),
        }


def rotate(angle: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """The fixed vector `xy [2]` turned by `angle [...]` about z: `[..., 2]`."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * xy[0] - s * xy[1], s * xy[0] + c * xy[1]], axis=-1)
