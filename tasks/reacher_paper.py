"""Reacher as the paper ran it: pybullet-gym's ReacherPyBulletEnv-v0 (roboschool-style), rebuilt on MuJoCo."""

from __future__ import annotations

import numpy as np
import torch

from mbrl_mujoco.tasks.base import Task
from mbrl_mujoco.tasks.reacher import PlanarArm, rotate


class ReacherPaper(PlanarArm, Task):
    """A planar two-link arm bringing its fingertip to a target, on the physics of pybullet-gym's
    `ReacherPyBulletEnv-v0`, the environment the paper ran (PyBullet loading pybullet-gym's `assets/mjcf/
    reacher.xml` through its roboschool robot classes), rebuilt in `reacher_paper.xml`.

    The shoulder turns freely; the elbow's ±3 rad limit is Bullet's velocity-level limit (below). Each joint is
    driven by a torque of 0.05 a. The arm is light (36 g per link) and weakly driven, and PyBullet's default link
    damping is a real part of its dynamics at the speeds it reaches (tens of rad/s). One semi-implicit Euler step
    of 0.0165 s per control step, no gravity.

    ## Observation (9), pybullet-gym's `Reacher.calc_state`

    | index | name        | meaning                                                                 | unit     |
    | ----- | ----------- | ----------------------------------------------------------------------- | -------- |
    | 0     | `target_x`  | target x (its slide joint's position, = world x)                        | m        |
    | 1     | `target_y`  | target y                                                                | m        |
    | 2     | `tip_dx`    | fingertip x − target x, **at the previous step's positions** (below)     | m        |
    | 3     | `tip_dy`    | fingertip y − target y, likewise                                        | m        |
    | 4     | `cos_theta` | cos θ, θ the shoulder angle (raw: the shoulder has no limits)           | –        |
    | 5     | `sin_theta` | sin θ                                                                   | –        |
    | 6     | `theta_dot` | 0.1 θ̇ (the "relative" speed of a revolute joint without a max velocity)  | 0.1 rad/s |
    | 7     | `gamma`     | γ / 3, the elbow angle mapped to [−1, 1] between its limits ±3          | 3 rad    |
    | 8     | `gamma_dot` | 0.1 γ̇                                                                   | 0.1 rad/s |

    Entries 6–8 are `Joint.current_relative_position`: a joint whose lower limit is below its upper one has its
    position mapped to 2 (q − mid) / (upper − lower); a joint whose max velocity is 0 has its speed × 0.1 if
    revolute. PyBullet reports the shoulder's limits as lower 1 > upper 0 ("no limit"), so θ is raw; the elbow's
    as (−3, 3), so γ is divided by 3 (by up to 1.26 here, since the elbow can overrun its limit); both report max
    velocity 0.

    Entries 2–3 read the fingertip's and the target's `getLinkState` positions, which after `stepSimulation` are
    Bullet's link transforms from before the position update: the kinematics of the previous step's joint
    positions. Bullet's step ends with q ← q + dt q̇ on the new q̇ (and nothing moves q after it), so those are
    q − dt q̇ of the current state; after a reset (q̇ = 0) they are current. This is measured: PyBullet's entries
    equal the planar kinematics of q − dt q̇ to 2e-9 m and differ from those of q by up to 4 cm. The observation
    is therefore still a function of (qpos, qvel).

    ## Action (2)

    | index | name       | meaning                                      | box     | unit          |
    | ----- | ---------- | -------------------------------------------- | ------- | ------------- |
    | 0     | `shoulder` | shoulder torque 0.05 · clip(a, −1, 1)         | [−1, 1] | 0.05 N·m      |
    | 1     | `elbow`    | elbow torque 0.05 · clip(a, −1, 1)            | [−1, 1] | 0.05 N·m      |

    ## Reward (the paper's Table 3, on this layout)

    r(s, a) = −‖(tip_dx, tip_dy)‖ − ‖a‖² with observations 2–3. Terms: `dist`, `ctrl`. pybullet-gym's own reward
    (potential progress, electricity and stuck-joint costs) is not used. Episodes never end early (pybullet-gym's
    `step` never returns done); they run the paper's 50 steps.

    ## Reset

    target x, target y ~ U(−0.27, 0.27) each (a square, not a disc), then θ, γ ~ U(−3.14, 3.14), all velocities
    0: `robot_specific_reset`, drawn in that order from one generator (so γ starts past the ±3 limit with
    probability 0.14/3.14).

    ## Parameters and where each comes from

    pybullet-gym paths are in benelot/pybullet-gym (`pybulletgym/envs/...`, commit bc68201); "measured" means read
    from PyBullet 3.2.7 after `loadMJCF` of pybullet-gym's `assets/mjcf/reacher.xml` with pybullet-gym's flags and
    scene settings, and confirmed by stepping it. `tests/test_tasks_paper_reacher.py` compares this task with
    PyBullet loading `reacher_paper.xml` the same way. Checked once by hand against pybullet-gym's own
    `ReacherBulletEnv` (its code at that commit, run with a stand-in for gym 0.17's spaces and seeding): the same
    generator seed gives the same start, and this task's observations and rewards stay within 7.4e-7 of its over
    30 episodes of 100 random steps.

    | parameter | value | source |
    | --- | --- | --- |
    | model file | `assets/mjcf/reacher.xml` | `roboschool/robots/manipulators/reacher.py` l. 9 (`MJCFBasedRobot('reacher.xml', 'body0', action_dim=2, obs_dim=9)`); `roboschool/robots/robot_bases.py` l. 111 (`assets/mjcf/`); the env: `roboschool/envs/manipulation/reacher_env.py`, registered as `ReacherPyBulletEnv-v0` in `envs/__init__.py` l. 28–33 (its 150-step limit is not the paper's 50) |
    | loading | `loadMJCF` with flags `URDF_USE_SELF_COLLISION` and `URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS`, nothing changed after | `robot_bases.py` l. 118–120; every joint's motor set to force 0 (l. 61, `disable_motor` l. 376–377) |
    | control period | 0.0165 s = timestep 0.0165 × frame skip 1, one physics step | `reacher_env.py` l. 13 (`SingleRobotEmptyScene(..., gravity=0.0, timestep=0.0165, frame_skip=1)`); `roboschool/scenes/scene_bases.py` l. 73 (`fixedTimeStep=timestep*frame_skip`, `numSubSteps=frame_skip`), l. 75–76 (one `stepSimulation`); measured `fixedTimeStep` 0.0165, `numSubSteps` 1. The MJCF's RK4 at 0.01 (l. 7) is never read |
    | integrator | semi-implicit Euler (velocity, then position with the new velocity) | Bullet's multibody world; MuJoCo's `Euler` with `eulerdamp` off is the same update with the damping explicit |
    | gravity | 0 | `reacher_env.py` l. 13, `scene_bases.py` l. 70 (`setGravity(0, 0, -0.0)`); measured. The MJCF's −9.81 is never read |
    | solver | 5 iterations, contact ERP 0.9 | `scene_bases.py` l. 65, 71, 73. Only the elbow limit uses it (one row: exact in one iteration) |
    | action | torque 0.05 · clip(a, −1, 1) per arm joint; box ±1 | `robots/manipulators/reacher.py` l. 25–26 (`set_motor_torque`, TORQUE_CONTROL, `robot_bases.py` l. 366–367); box: `robot_bases.py` l. 24–25. The MJCF's gear-200 motors (l. 35–38) are never read |
    | links | mass 0.035604716 kg each, centre of mass mid-link (0.05 m from its joint), inertia (5.934e-5, 1.4835e-4, 1.4835e-4) kg·m² | measured `getDynamicsInfo` of links `body0`, `body1`: capsule r 0.01, length 0.1, density 1000 (MuJoCo's compiler gives the same mass); the inertia is that of a 0.2 × 0.1 × 0.1 m box (Bullet's compound-shape approximation, the capsule's bounding box grown by a 0.04 m margin), where MuJoCo's compiler gives I_zz = 3.5e-5 |
    | fingertip | mass 0.0041888 kg (sphere r 0.01), inertia 2/5 m r² = 1.6755e-7, 0.11 m beyond the elbow | measured `getDynamicsInfo` of link `fingertip`; position: `reacher.xml` l. 23 |
    | geometry | shoulder at (0, 0, 0.01), elbow 0.1 m along the upper arm, fingertip 0.11 m along the forearm | `reacher.xml` l. 17–24; measured link states |
    | shoulder | not limited | `reacher.xml` l. 19 (`limited="false"`); measured lower 1 > upper 0 |
    | elbow | limits ±3, enforced (below) | `reacher.xml` l. 21; measured lower −3, upper 3, and stepping |
    | target | two slides limited to ±0.27, never moving (nothing acts on them) | `reacher.xml` l. 29–31; measured |
    | joint damping, friction, armature | 0 | measured `getJointInfo` jointDamping 0, jointFriction 0: the file's default `armature="1" damping="1"` (l. 4) is not read by PyBullet's loader, which has no armature |
    | link damping | every link: F = −k m (1 + ‖v‖) v at its centre of mass, τ = −k I (1 + ‖ω‖) ω, k = 0.04 | btMultiBody's default `m_linearDamping`, `m_angularDamping` = 0.04, applied with these K1 = K2 = k terms in `computeAccelerationsArticulatedBodyAlgorithmMultiDof`; left on by pybullet-gym; measured: turning it off changes the elbow speed by a median 2.4 rad/s, at most 17 rad/s, within 50 steps of random actions |
    | speed clamp | every joint speed clipped to ±100 rad/s, after the free update and after the constraint impulse | btMultiBody's `m_maxCoordinateVelocity` = 100 (`applyDeltaVeeMultiDof`); measured: constant full torque drives both arm joints to exactly ±100 |
    | limit law | a row only while the joint is at or past a limit at the step's start (penetration p ≤ 0); it keeps the velocity away from the limit ≥ 0.2 (−p) / dt if −p < 0.04, else ≥ 0 | `btMultiBodyJointLimitConstraint::createConstraintRows` (ERP `m_erp` = 0.2; past `m_splitImpulsePenetrationThreshold` = −0.04 the correction goes to the split impulse, which multibodies drop); measured: inside the limit nothing stops the joint (a fast elbow overruns ±3 by up to 0.8 rad), an overrun of 0.005 comes back at 0.2·0.005/dt, one of 0.045 stays where it is |
    | collisions | none | `contype="0"` on every geom (the file's default, l. 5), which PyBullet's loader reads; measured: no contact points |
    | reset | above | `robots/manipulators/reacher.py` l. 11–21 (`TARG_LIMIT = 0.27`, l. 6) |
    | observation | above | `robots/manipulators/reacher.py` l. 28–44; `robot_bases.py` l. 310–315 (limits and max velocity from `getJointInfo`), l. 324–339 (`current_relative_position`), l. 241–246 and 258–259 (positions from `getLinkState`) |

    ## Notes: how the MuJoCo model expresses them

    - The link damping is in the model (`reacher_paper.xml`): its linear part as the shoulder's joint damping (the
      upper arm), a fixed tendon over shoulder + elbow (the forearm's and fingertip's rotation) and spatial
      tendons to anchors 1e6 m away along x and y (their centre-of-mass velocity, exact to 2e-7); its quadratic
      part as MuJoCo's ellipsoid fluid model (blunt and angular drag, which for a sphere is exactly −c ‖v‖ v and
      −c ‖ω‖ ω) on a sphere at each link's centre of mass. All explicit, as in Bullet.
    - The elbow limit and the speed clamp are `post_step`, after each control step (= physics step): from the
      state after MuJoCo's unconstrained step it recovers the step's start (q − dt q̇), clamps, applies Bullet's
      limit impulse through the arm's mass matrix at the start configuration, clamps again, and moves q by dt
      times the change in q̇. MuJoCo's own constraints are off (`<flag constraint="disable"/>`), so the model has
      no constraint rows and rollouts stay batched; the ranges remain in the file for PyBullet and for the
      observation. Every simulator of this task must call `post_step` after each control step.
    - The target's ±0.27 limits are not applied by MuJoCo or `post_step`: nothing ever moves the target.
    - pybullet-gym loaded its file as is: PyBullet's own inertias (above), link damping on, speed clamp 100, no
      armature and no joint damping, gear-200 actuators ignored. Our PyBullet backend
      (`mbrl_mujoco/sim/pybullet_sim.py`) loads a flattened copy of this file instead, with MuJoCo's compiled
      inertias (here PyBullet's own, so the same), link damping off, the clamp at 1e4 rad/s and MuJoCo's joint
      damping as explicit torques; it cannot read the tendons or the fluid spheres, so on `--backend pybullet`
      this task runs without most of its link damping (only the shoulder's joint damping is applied), though
      with the elbow limit and speed clamp (from `post_step` and PyBullet's own limit, which follow the same law).
    """

    name = "reacher"
    variant = "paper"
    xml_file = "reacher_paper.xml"
    gym_id = "mbrl_mujoco/ReacherPaper-v0"
    obs_names = (
        "target_x", "target_y", "tip_dx", "tip_dy", "cos_theta", "sin_theta", "theta_dot", "gamma", "gamma_dot",
    )  # fmt: skip
    frame_skip = 1
    horizon = 50
    episodes = 50
    reward_formula = "-‖fingertip - target‖ - ‖a‖²"

    target_limit = 0.27
    """The target's x and y are each drawn from U(−0.27, 0.27) (pybullet-gym's `TARG_LIMIT`)."""
    arm_reset = 3.14
    """Both arm angles are drawn from U(−3.14, 3.14)."""
    revolute_speed_scale = 0.1
    """pybullet-gym's relative speed of a revolute joint whose max velocity is 0: q̇ × 0.1."""
    max_joint_speed = 100.0
    """Bullet's `m_maxCoordinateVelocity`: every joint speed is clipped to ±100 rad/s."""
    limit_erp = 0.2
    """Bullet's `m_erp`: the share of a small limit overrun corrected per step."""
    limit_split = 0.04
    """Bullet's split-impulse penetration threshold (rad): past it, a limit corrects no position."""

    def __init__(self):
        m = self.model
        self._read_arm(m)
        self._elbow_low, self._elbow_high = m.joint("elbow").range
        # The arm's mass matrix (for the limit impulse): masses, centres of mass and I_zz of the upper arm, and of
        # the forearm and fingertip in the forearm's frame
        upper, forearm, tip = (m.body(n) for n in ("upper_arm", "forearm", "fingertip"))
        self._upper = (float(upper.mass[0]), upper.ipos[:2].copy(), float(upper.inertia[2]))
        self._outer = [
            (float(forearm.mass[0]), forearm.ipos[:2].copy(), float(forearm.inertia[2])),
            (float(tip.mass[0]), tip.pos[:2] + tip.ipos[:2], float(tip.inertia[2])),
        ]

    # ------------------------------------------------------------------------------------------ kinematics

    def previous_qpos(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """The joint positions at the start of the last step, q − dt q̇ (`[..., nq]`), whose kinematics PyBullet's
        link states report after it."""
        previous = np.array(qpos, dtype=np.float64, copy=True)
        previous[..., self._arm_qpos] -= self.dt * qvel[..., self._arm_qvel]
        previous[..., self._target_qpos] -= self.dt * qvel[..., self._target_qvel]
        return previous

    def mass_matrix(self, elbow: np.ndarray) -> np.ndarray:
        """The arm's joint-space mass matrix `[..., 2, 2]` (shoulder, elbow) at elbow angle `elbow [...]`."""
        m0, c0, i0 = self._upper
        m00 = np.full(np.shape(elbow), i0 + m0 * c0 @ c0)
        m01 = np.zeros(np.shape(elbow))
        m11 = np.zeros(np.shape(elbow))
        for mass, com, inertia in self._outer:
            arm = rotate(elbow, com)  # elbow → centre of mass, in the upper arm's frame
            to_com = self._upper_arm_xy + arm  # shoulder → centre of mass
            m00 += inertia + mass * (to_com**2).sum(-1)
            m01 += inertia + mass * (arm * to_com).sum(-1)
            m11 += inertia + mass * (com @ com)
        return np.stack([np.stack([m00, m01], -1), np.stack([m01, m11], -1)], -2)

    # ------------------------------------------------------------------------------------------ the task

    def observation(self, qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray) -> np.ndarray:
        previous = self.previous_qpos(qpos, qvel)
        to_target = self.fingertip_xy(previous) - self.target_xy(previous)
        theta = qpos[..., self._arm_qpos[0]]
        gamma = qpos[..., self._arm_qpos[1]]
        middle, half = (self._elbow_high + self._elbow_low) / 2, (self._elbow_high - self._elbow_low) / 2
        speed = self.revolute_speed_scale * qvel[..., self._arm_qvel]
        return np.concatenate(
            [
                qpos[..., self._target_qpos],
                to_target,
                np.stack([np.cos(theta), np.sin(theta), speed[..., 0], (gamma - middle) / half, speed[..., 1]], -1),
            ],
            axis=-1,
        )

    def reset_state(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        m = self.model
        qpos, qvel = m.qpos0.copy(), np.zeros(m.nv)
        # robot_specific_reset's order: target x, target y, shoulder, elbow
        limits = [self.target_limit] * 2 + [self.arm_reset] * 2
        for address, limit in zip([*self._target_qpos, *self._arm_qpos], limits):
            qpos[address] = rng.uniform(low=-limit, high=limit)
        return qpos, qvel

    def post_step(self, qpos: np.ndarray, qvel: np.ndarray, dt: float) -> None:
        """Bullet's speed clamp and elbow limit, in place on the state after one unconstrained physics step
        (`[..., nq]`, `[..., nv]`); see the class docstring."""
        speed = qvel[..., self._arm_qvel]  # after the free update, unclamped
        elbow_start = qpos[..., self._arm_qpos[1]] - dt * speed[..., 1]
        free = np.clip(speed, -self.max_joint_speed, self.max_joint_speed)
        # A limit row exists while the step starts at or past the limit (penetration p ≤ 0); it keeps the
        # velocity away from the limit at least 0.2 |p| / dt (|p| < 0.04) or 0 (beyond).
        change = np.zeros(np.shape(elbow_start))
        for penetration, away in ((elbow_start - self._elbow_low, 1.0), (self._elbow_high - elbow_start, -1.0)):
            active = penetration <= 0
            target = np.where(penetration > -self.limit_split, -penetration * self.limit_erp / dt, 0.0)
            shortfall = target - away * free[..., 1]
            change = np.where(active & (shortfall > 0), away * shortfall, change)
        # The impulse acts on the elbow joint: Δq̇ = M⁻¹ (0, 1) λ, i.e. the shoulder moves by −M01/M00 of the elbow
        mass = self.mass_matrix(elbow_start)
        kick = np.stack([-mass[..., 0, 1] / mass[..., 0, 0] * change, change], -1)
        new = np.clip(free + kick, -self.max_joint_speed, self.max_joint_speed)
        qpos[..., self._arm_qpos] += dt * (new - speed)
        qvel[..., self._arm_qvel] = new

    def reward_terms(self, obs: torch.Tensor, act: torch.Tensor) -> dict[str, torch.Tensor]:
        return {
            "dist": -torch.hypot(obs[..., self.obs.tip_dx], obs[..., self.obs.tip_dy]),
            "ctrl": -(act**2).sum(-1),
        }
