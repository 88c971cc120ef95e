"""Inverted double pendulum as the paper ran it: pybullet-gym's InvertedDoublePendulumMuJoCoEnv-v0, on MuJoCo."""

from __future__ import annotations

import numpy as np

from mbrl_mujoco.tasks.base import BulletWorld
from mbrl_mujoco.tasks.inverted_double_pendulum import InvertedDoublePendulum


class InvertedDoublePendulumPaper(InvertedDoublePendulum):
    """Double cart-pole balancing on the physics of pybullet-gym's `InvertedDoublePendulumMuJoCoEnv-v0`, the
    environment the paper ran (PyBullet loading pybullet-gym's own `inverted_double_pendulum.xml`), rebuilt in
    `inverted_double_pendulum_paper.xml`.

    A cart slides on a rail limited to ±1 m and carries two poles on unlimited hinges; γ is the second pole's
    angle relative to the first. A torque of 200 a pushes the cart. One semi-implicit Euler step of 0.0165 s per
    control step.

    ## Observation (11), pybullet-gym's `calc_state` (gym's InvertedDoublePendulum-v2 layout)

    | index | name               | meaning                                                  | unit  |
    | ----- | ------------------ | -------------------------------------------------------- | ----- |
    | 0     | `x`                | cart position on the rail                                | m     |
    | 1     | `sin_theta`        | sin θ, first pole's angle from upright                   | –     |
    | 2     | `sin_gamma`        | sin γ, second pole's angle relative to the first         | –     |
    | 3     | `cos_theta`        | cos θ                                                    | –     |
    | 4     | `cos_gamma`        | cos γ                                                    | –     |
    | 5     | `x_dot`            | clip(ẋ, −10, 10), cart velocity                          | m/s   |
    | 6     | `theta_dot`        | clip(θ̇, −10, 10), first hinge's angular velocity         | rad/s |
    | 7     | `gamma_dot`        | clip(γ̇, −10, 10), second hinge's angular velocity        | rad/s |
    | 8     | `constraint_x`     | always 0 (pybullet-gym's `qfrc_constraint` placeholder)  | –     |
    | 9     | `constraint_theta` | always 0                                                 | –     |
    | 10    | `constraint_gamma` | always 0                                                 | –     |

    ## Action (1)

    | index | name    | meaning                                                  | box     | unit  |
    | ----- | ------- | -------------------------------------------------------- | ------- | ----- |
    | 0     | `slide` | force on the slider, 200 · clip(a, −1, 1)                | [−1, 1] | 200 N |

    ## Reward (the paper's Table 3, on this layout)

    r(s, a) = −θ² − γ² − 0.001 θ̇² − 0.005 γ̇², with θ = arcsin(clip(observation 1, −1, 1)), γ = arcsin(clip(
    observation 2, −1, 1)), θ̇ = observation 6 and γ̇ = observation 7: the CLIPPED hinge velocities clip(θ̇, ±10)
    and clip(γ̇, ±10) (γ̇ relative to the first pole), as pybullet-gym observes them. Terms as in the gymnasium
    variant: `theta`, `gamma`, `theta_speed`, `gamma_speed`. pybullet-gym's own reward (alive bonus, tip height,
    `done` when the tip is low) is not used and the episode never ends early: it runs its 100 steps.

    ## Reset

    x = 0, ẋ = 0, (θ, γ) ~ U(−0.1, 0.1)² drawn as one call of size 2, θ̇ = γ̇ = 0 (`robot_specific_reset` sets
    both hinges with zero velocity; the slider comes back at rest at 0 from the state saved after the first
    reset, `InvertedDoublePendulumMuJoCoEnv.reset`).

    ## Parameters and where each comes from

    pybullet-gym paths are in benelot/pybullet-gym (`pybulletgym/envs/...`); "measured" means read from PyBullet
    3.2.7 after `loadMJCF` of pybullet-gym's file with pybullet-gym's flags and scene settings, and confirmed by
    stepping it.

    | parameter | value | source |
    | --- | --- | --- |
    | control period | 0.0165 s = timestep 0.0165 × frame skip 1 | `mujoco/envs/pendulum/inverted_double_pendulum_env.py` l. 13; `mujoco/scenes/scene_bases.py` l. 75, 77–78; measured |
    | integrator | semi-implicit Euler | Bullet's multibody world; over 100 steps this model equals the written-out equations to 1e-12 and PyBullet run as pybullet-gym ran it to 1e-6 (tests) |
    | gravity | (0, 0, −9.8) | `inverted_double_pendulum_env.py` l. 13, `scene_bases.py` l. 72; measured; the MJCF's (1e-5, 0, −9.81) is never read |
    | action | clip(a, −1, 1), torque 200 a on the slider | `mujoco/robots/pendula/inverted_double_pendulum.py` l. 23; box ±1: `mujoco/robots/robot_bases.py` l. 25–26 (the MJCF's gear 500 is never read) |
    | cart | mass 10.471976, inertia (0.069813, 0.174533, 0.174533) | measured `getDynamicsInfo` of link `cart` |
    | poles | each mass 4.198739, centre of mass 0.3 along the pole, inertia (0.217565, 0.217565, 0.020224) about it | measured `getDynamicsInfo` of links `pole`, `pole2` (bounding box of the capsule with Bullet's 0.04 margin; MuJoCo's compiler: I = 0.1550) |
    | second hinge | 0.6 above the first | measured `getJointInfo` (parent frame 0.3 from the first pole's centre of mass) |
    | slider | limited to [−1, 1], at 1 (margin 0.01 ignored) | measured `getJointInfo`; `assets/mjcf/inverted_double_pendulum.xml` l. 31; measured impacts |
    | hinges | not limited | `inverted_double_pendulum.xml` l. 34, 37 (no `limited`, no default); measured lower 1 > upper 0 |
    | joint damping, friction, armature | 0 | measured jointDamping 0: the file's default `damping="0.05"` (l. 22) is not read |
    | link damping | F = −m k (1 + ‖v‖) v, τ = −I k (1 + ‖ω‖) ω per link, k = 0.04 | btMultiBody's default damping, left on by pybullet-gym; measured |
    | joint limit law | past the limit by p < 0.04 m: next velocity −0.2 p / dt | measured (ERP 0.2) |
    | observation | as above; entries 8–10 are `np.zeros(3)` | `inverted_double_pendulum.py` l. 26–41 |
    | reset | hinges U(−0.1, 0.1) each, one draw of size 2 | `inverted_double_pendulum.py` l. 15–19 |

    ## Notes

    As for `InvertedPendulumPaper`: the link damping is MuJoCo fluid drag on massless spheres at the centres of
    mass; the limit reproduces Bullet's Baumgarte law below 0.04 m of overshoot to about 1e-4, and not Bullet's
    dead stop beyond it or its 100 N·s impulse cap (under random actions 36 % of 200 episodes touched a limit,
    none went 0.04 m past it); PyBullet's 100 rad/s joint-speed clamp is not modelled (random ±1 actions reach
    33 rad/s). The double pendulum is chaotic, so trajectories from equal states part at the rate rounding
    errors grow. pybullet-gym loaded its file with PyBullet's own inertias and link damping on; our PyBullet
    backend writes the compiled inertias (the same numbers here) but turns link damping off and does not
    translate fluid forces, so on that backend this task runs without the link damping.
    """

    bullet_world = BulletWorld(link_damping=0.04)  # Bullet's default, left on by pybullet-gym; the MJCF's drag spheres reproduce it
    variant = "paper"
    xml_file = "inverted_double_pendulum_paper.xml"
    gym_id = "mbrl_mujoco/InvertedDoublePendulumPaper-v0"
    obs_names = (*InvertedDoublePendulum.obs_names[:8], "constraint_x", "constraint_theta", "constraint_gamma")
    frame_skip = 1

    reset_noise = 0.1
    """Half-width of pybullet-gym's uniform draw of the two hinge angles."""
    obs_clip = 10.0
    """pybullet-gym clips the three joint velocities to ±10 in the observation."""

    def __init__(self):
        self._find_joints()  # the gymnasium variant's, without its rail-limit sensor (this layout has none)

    def observation(self, qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray) -> np.ndarray:
        x = qpos[..., self._qpos_x]
        angles = qpos[..., self._qpos_angles]
        return np.concatenate(
            [
                x[..., None],
                np.sin(angles),
                np.cos(angles),
                np.clip(qvel[..., self._qvel], -self.obs_clip, self.obs_clip),
                np.zeros((*x.shape, 3)),
            ],
            axis=-1,
        )

    def reset_state(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        qpos, qvel = np.zeros(self.model.nq), np.zeros(self.model.nv)
        qpos[self._qpos_angles] = rng.uniform(-self.reset_noise, self.reset_noise, size=2)
        return qpos, qvel
