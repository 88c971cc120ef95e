"""Inverted pendulum as the paper ran it: pybullet-gym's InvertedPendulumMuJoCoEnv-v0, rebuilt on MuJoCo."""

from __future__ import annotations

import numpy as np

from mbrl_mujoco.tasks.base import BulletWorld
from mbrl_mujoco.tasks.inverted_pendulum import InvertedPendulum


class InvertedPendulumPaper(InvertedPendulum):
    """Cart-pole balancing on the physics of pybullet-gym's `InvertedPendulumMuJoCoEnv-v0`, the environment the
    paper ran (PyBullet loading pybullet-gym's own `inverted_pendulum.xml`), rebuilt in
    `inverted_pendulum_paper.xml`.

    A cart slides on a rail limited to ±1 m and carries a pole on an UNLIMITED hinge, so the pole can fall and
    swing round; a torque of 100 a pushes the cart. One semi-implicit Euler step of 0.0165 s per control step.

    ## Observation (4), pybullet-gym's `calc_state` (the joint positions, then the joint velocities)

    | index | name        | meaning                                                  | unit  |
    | ----- | ----------- | -------------------------------------------------------- | ----- |
    | 0     | `x`         | cart position on the rail                                | m     |
    | 1     | `theta`     | pole angle from upright, unwrapped (not folded to ±π)    | rad   |
    | 2     | `x_dot`     | cart velocity                                            | m/s   |
    | 3     | `theta_dot` | pole angular velocity                                    | rad/s |

    ## Action (1)

    | index | name    | meaning                                                  | box     | unit  |
    | ----- | ------- | -------------------------------------------------------- | ------- | ----- |
    | 0     | `slide` | force on the slider, 100 · clip(a, −1, 1)                | [−1, 1] | 100 N |

    ## Reward (the paper's Table 3, on this layout)

    r(s, a) = −θ² with θ = observation 1, one term, `angle`. θ is the hinge's position as PyBullet reports it, so
    it keeps growing past ±π when the pole swings round. pybullet-gym's own reward (1 per step, `done` at
    |θ| > 0.2) is not used, and the episode never ends early (the authors ignored `done`): it runs its 100 steps.

    ## Reset

    x = 0, ẋ = 0, θ ~ U(−0.1, 0.1), θ̇ = 0: pybullet-gym resets only the hinge (`robot_specific_reset`,
    `reset_current_position(u, 0)`) and restores the slider from the state it saved after its first reset
    (`InvertedPendulumMuJoCoEnv.reset`, `restoreState`), which is at rest at 0.

    ## Parameters and where each comes from

    pybullet-gym paths are in benelot/pybullet-gym (`pybulletgym/envs/...`); "measured" means read from PyBullet
    3.2.7 after `loadMJCF` of pybullet-gym's file with pybullet-gym's flags and scene settings
    (`URDF_USE_SELF_COLLISION | URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS`, gravity, timestep, 5 solver
    iterations), and confirmed by stepping it.

    | parameter | value | source |
    | --- | --- | --- |
    | control period | 0.0165 s = timestep 0.0165 × frame skip 1 | `mujoco/envs/pendulum/inverted_pendulum_env.py` l. 14 (`SingleRobotEmptyScene(..., timestep=0.0165, frame_skip=1)`); `mujoco/scenes/scene_bases.py` l. 75 (`fixedTimeStep=timestep*frame_skip`, `numSubSteps=frame_skip`), l. 77–78 (one `stepSimulation` per step); measured `fixedTimeStep` 0.0165, `numSubSteps` 1 |
    | integrator | semi-implicit Euler (velocity, then position) | Bullet's multibody world; over 100 steps this model equals the written-out equations to 1e-14 and PyBullet run as pybullet-gym ran it to 4e-8 (tests) |
    | gravity | (0, 0, −9.8) | `inverted_pendulum_env.py` l. 14 (`gravity=9.8`), `scene_bases.py` l. 72; measured; the MJCF's 9.81 is never read |
    | action | clip(a, −1, 1), torque 100 a on the slider | `mujoco/robots/pendula/inverted_pendulum.py` l. 24; action box ±1: `mujoco/robots/robot_bases.py` l. 25–26 |
    | cart | mass 10.471976, inertia (0.069813, 0.174533, 0.174533) | measured `getDynamicsInfo` of link `cart` (capsule volume × 1000; inertia of its bounding box) |
    | pole | mass 5.018592, centre of mass (0.0005, 0, 0.3), inertia (0.266390, 0.266540, 0.026651) about it in the pole frame's axes | measured `getDynamicsInfo` of link `pole`: Bullet's bounding-box inertia of the fromto capsule with its 0.04 collision margin, where MuJoCo's compiler gives the same capsule I_yy = 0.1887 |
    | slider | limited to [−1, 1] | measured `getJointInfo` (lower −1, upper 1), from `assets/mjcf/inverted_pendulum.xml` l. 15 |
    | hinge | not limited | `inverted_pendulum.xml` l. 18 (`limited="false"`); measured lower 1 > upper 0 (PyBullet's "no limit"), continuous joint; the pole falls past π/2 |
    | joint damping, friction, armature | 0 | measured `getJointInfo` jointDamping 0, jointFriction 0: the file's default `damping="1"` (l. 4) is not read by PyBullet's loader |
    | link damping | every link: F = −m k (1 + ‖v‖) v at its centre of mass, τ = −I k (1 + ‖ω‖) ω, k = 0.04 | btMultiBody's default linear and angular damping, left on by pybullet-gym; measured: turning it off changes θ̇ by up to 2 rad/s within 100 steps, keeping it reproduces PyBullet to 1e-8 |
    | joint limit law | past the limit by p < 0.04 m: next velocity −0.2 p / dt | measured (ERP 0.2): the overshoot shrinks by 0.8 per step |
    | collisions | none | the file's default `contype="0"` (l. 5), which PyBullet's loader reads; measured: no contact points |

    ## Notes: how the MuJoCo model expresses them, and what differs

    - The link damping is MuJoCo's ellipsoid fluid model on one invisible, massless, non-colliding sphere per body
      at its centre of mass, whose viscous and quadratic drag have exactly Bullet's form (derivation in the XML).
      Its added-mass forces are made negligible by a fluid density of 1e-12.
    - The joint limit is a MuJoCo limit whose reference acceleration is Bullet's law (`solreflimit` = (−0.2/dt²,
      −1/dt)) at the largest impedance MuJoCo allows, 0.9999: Bullet's velocity after an impact is reproduced to
      about 1e-4 of the correction. Not reproduced: past 0.04 m (only impacts faster than 0.04/dt = 2.4 m/s get
      there) Bullet stops the cart dead where it is (its split-impulse branch, whose position correction
      multibodies drop), and it caps a limit impulse at 100 N·s. Under random actions no episode of 200 got there
      (10 % touched a limit at all).
    - The joint-speed clamp of PyBullet (100 rad/s or m/s) is not modelled; the task stays far below it
      (random ±1 actions reach 11 rad/s).
    - pybullet-gym loaded its file as is: PyBullet's own inertias (above), body frames as written (the joints sit at
      the body origins, so nothing needs moving), no armature and no joint damping (none is read), link damping
      on. Our PyBullet backend (`mbrl_mujoco/sim/pybullet_sim.py`) instead writes MuJoCo's compiled inertias
      (here PyBullet's own, so they agree) and turns PyBullet's link damping off, and it does not translate
      MuJoCo's fluid forces: on that backend this task runs without the link damping.
    - The observation uses qpos and qvel only.
    """

    bullet_world = BulletWorld(link_damping=0.04)  # Bullet's default, left on by pybullet-gym; the MJCF's drag spheres reproduce it
    variant = "paper"
    xml_file = "inverted_pendulum_paper.xml"
    gym_id = "mbrl_mujoco/InvertedPendulumPaper-v0"
    frame_skip = 1

    reset_noise = 0.1
    """Half-width of pybullet-gym's uniform draw of the hinge angle (`robot_specific_reset`)."""

    def reset_state(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        qpos, qvel = np.zeros(self.model.nq), np.zeros(self.model.nv)
        qpos[self._qpos[1]] = rng.uniform(-self.reset_noise, self.reset_noise)
        return qpos, qvel
