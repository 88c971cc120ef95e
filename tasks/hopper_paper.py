"""Hopper, the paper's variant: pybullet-gym's HopperMuJoCoEnv-v0 (PyBullet loading pybullet-gym's MJCF), on MuJoCo."""

from __future__ import annotations

from dataclasses import replace

import torch

from mbrl_mujoco.tasks.base import PYBULLET_GYM_STADIUM
from mbrl_mujoco.tasks.walker_paper import PaperWalker
from mbrl_mujoco.tasks.hopper import Hopper



class HopperPaper(PaperWalker):
    """The hopper the paper ran (`MB_trainer.py` makes `HopperMuJoCoEnv-v0`), rebuilt on MuJoCo (`hopper_paper.xml`).

    Sources: benelot/pybullet-gym at bc68201 (files below relative to `pybulletgym/envs/`), read, and PyBullet 3.2.7
    run here on pybullet-gym's own code and file (its env classes driven through a small gym shim), with
    `getJointInfo`, `getDynamicsInfo`, `getLinkState` and stepping. "Measured" means that run.

    ## Observation (11): pybullet-gym's `Hopper.calc_state`, qpos[1:] then qvel clipped to ±10

    | index | name         | meaning                                                                  | unit  |
    | ----- | ------------ | ------------------------------------------------------------------------ | ----- |
    | 0     | `height`     | rootz: height of the pitch hinge's point, 0 where loaded; −0.040 standing | m     |
    | 1     | `pitch`      | rooty, the torso angle (0 upright)                                       | rad   |
    | 2     | `thigh`      | thigh joint angle, limits [−150°, 0]                                     | rad   |
    | 3     | `leg`        | leg (knee) joint angle, limits [−150°, 0]                                | rad   |
    | 4     | `foot`       | foot joint angle, limits [−45°, 45°]                                     | rad   |
    | 5     | `vx`         | rootx velocity ẋ (of the same point)                                     | m/s   |
    | 6     | `vz`         | rootz velocity ż                                                         | m/s   |
    | 7     | `pitch_dot`  | rooty velocity                                                           | rad/s |
    | 8–10  | `<joint>_dot`| thigh, leg, foot joint velocities                                        | rad/s |

    `calc_state` (`mujoco/robots/locomotors/hopper.py:18-25`) reads `getJointState` of every joint in
    `ordered_joints`, the three root joints included (`add_ignored_joints=True`, hopper.py:14;
    `robot_bases.py:82-89`), and returns positions [1:] and `np.clip(velocities, -10, 10)`, as float32. Entries
    5–10 are clipped here too; the state is not. What the root joints read in PyBullet: PyBullet ignores MJCF's `ref`
    (rootz has `ref="1.25"` in pybullet-gym's file), so rootz reads 0 where the file put the torso (measured: 0 at
    load), and pybullet-gym's root joints sit at `pos="0 0 0"` in global coordinates, i.e. at the world origin,
    1.25 m below the torso's middle (measured: the torso link's frame at the origin, its centre of mass at 1.25).
    So rootx/rootz are the position of the point under the torso at floor level, not of the torso's middle.
    Measured standing (dropped from the loaded pose, zero action): observation 0 settles at −0.0399 to −0.0400
    before the hopper tips (the foot capsule's bottom is 0.04 above the floor where loaded); on MuJoCo, −0.0400.

    ## Action (3)

    | index | name    | meaning              | box     | unit         |
    | ----- | ------- | -------------------- | ------- | ------------ |
    | 0–2   | `thigh`, `leg`, `foot` | joint torque 75 · a | [−1, 1] | N·m per unit |

    Torque = power · power_coef · clip(a, −1, 1) = 0.75 · 100 · clip(a) (`WalkerBase.apply_action`,
    `walker_base.py:24-31`; power 0.75, hopper.py:13; power_coef 100 for every non-root joint, `robot_bases.py:95`;
    the MJCF's gear 200 is never read). Measured: the torques sent for a = (2, −0.5, 0.25) are (75, −37.5, 18.75), and
    they act through all four substeps (the joint velocities after one step equal M⁻¹τ·0.0165).

    ## Reward (the paper's Table 3, on this layout)

    r(s, a) = ẋ − 0.1‖a‖² − 3h² + 1 with ẋ = observation 5 and h = observation 0, as the authors' code reads them.
    Terms: `forward` = ẋ, `ctrl` = −0.1‖a‖², `height` = −3h², `alive` = 1. Standing, h = −0.04 costs 0.0048 a step.
    No early termination (the authors ignored `done`); 500 steps, 100 episodes (Table 2).

    ## Reset

    Every joint, the three root joints included, at U(−0.1, 0.1), every velocity 0 (`WalkerBase.robot_specific_reset`,
    `walker_base.py:14-17`, over `ordered_joints`). qpos is drawn as one `uniform` call of 6 numbers. Half of the
    time the thigh or the leg starts above its upper limit 0 (see the notes).

    ## Physics (`hopper_paper.xml`)

    | parameter | value | source |
    | --------- | ----- | ------ |
    | control period | 0.0165 s = 4 × 0.0165/4 | `StadiumScene(timestep=0.0165/4, frame_skip=4)`, `walker_base_env.py:17`; one `stepSimulation` of `fixedTimeStep` 0.0165 with `numSubSteps` 4 (`roboschool/scenes/scene_bases.py:70-76`); measured `getPhysicsEngineParameters` |
    | gravity | 9.8 | `scene_bases.py:72`, measured (the MJCF's option is not read) |
    | integrator | semi-implicit Euler | Bullet's multibody step; MuJoCo's Euler (no damping, so nothing implicit) |
    | masses, kg | torso 3.665192, thigh 4.057890, leg 2.781357, foot 5.315574 | measured `getDynamicsInfo`: density 1000 × capsule volume |
    | inertias | PyBullet's: each link's bounding box widened by Bullet's 0.04 margin | measured `getDynamicsInfo` (e.g. torso 0.112644, 0.112644, 0.019792; MuJoCo's own capsule formula gives others) |
    | centres of mass | capsule middles (torso at 1.25 above the hinge) | measured `getDynamicsInfo` / `getLinkState` |
    | joint damping, armature, stiffness | none | measured `getJointInfo` damping 0; `BulletMJCFImporter.cpp` parses none (armature and damping are TODO comments) |
    | joint limits | thigh, leg [−150°, 0]; foot [±45°]; root unlimited | measured `getJointInfo` (degrees converted); enforced: `btMultiBodyJointLimitConstraint` for each revolute joint with lower ≤ upper (`URDF2Bullet.cpp`), measured |
    | friction | 0.64 = 0.8 (links, the MJCF's `friction="0.8 .1 .1"`) × 0.8 (floor, `scenes/stadium.py:33`) | Bullet multiplies (`btManifoldResult::calculateCombinedFriction`); spinning and rolling 0 (the loader reads them only for condim > 3; measured 0) |
    | restitution | 0 = 0 (links) × 0.5 (floor) | measured, `calculateCombinedRestitution` |
    | self-collision | none | `URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS` (`robot_bases.py:123`) on a chain; measured: overlapping links make no contact. Here the links' conaffinity 0 gives the same contacts (robot against floor) in both engines |

    ## Notes

    - Contacts and limits: Bullet's are hard (velocity constraints, contact ERP 0.9, limit ERP 0.2 per substep;
      measured: a thigh driven into its limit overshoots 0.023 rad, then the excess shrinks by 0.41 per control
      step). MuJoCo's are soft. Limits: `solref` of two timesteps at damping ratio 1.2, which gives Bullet's 0.41
      per step. Contacts (`contacts`, `walker_paper.py`): `erp`, the default, stiffness LAUNCH_ERP / h² and damping
      1 / h, so that a foot reset up to 10 cm inside the floor is thrown out as contact ERP 0.9 throws it (about
      30 % of resets, at up to 10 m/s, benchmarks/walkers_world.py); `stiff`, the earlier law (two timesteps,
      critically damped), pushes it out at under 3.5 m/s. Free flight away from limits agrees with PyBullet to
      1e-6 (tests/test_tasks_paper_locomotion.py); contacts and limit impacts differ as two engines' do.
    - A joint that starts more than 0.04 rad beyond its limit (the thigh or leg, from the reset) stays there in
      PyBullet, blocked outward but with no push back (Bullet's split-impulse branch, whose position correction
      multibody limits never apply; measured: 0.06 and 0.3 rad stay put), until it moves inside (measured: within
      0–3 steps under random actions). MuJoCo pushes it back within a few steps. Not expressible in MuJoCo.
    - Not reproduced on MuJoCo (the pybullet backend runs them: pybullet-gym's world, `bullet_world`): Bullet's
      default link damping, which pybullet-gym leaves on: each link feels
      −0.04·m·(1 + |v|)·v at its centre of mass and −0.04·I·(1 + |ω|)·ω (`btMultiBody.cpp`, measured: free
      flight at 1 m/s loses 0.13 % a step). MuJoCo's fluid model cannot give every body both terms with one
      viscosity. Also Bullet's clamp of every joint speed at 100 after constraint impulses, and float32 observations.
    - Random-policy returns over 200 episodes of 500 steps: benchmarks/walkers_world.py, on both engines.
    """

    name = "hopper"
    variant = "paper"
    xml_file = "hopper_paper.xml"
    gym_id = "mbrl_mujoco/HopperPaper-v0"
    obs_names = Hopper.obs_names
    frame_skip = 4
    horizon = Hopper.horizon
    episodes = Hopper.episodes
    reward_formula = "ẋ - 0.1‖a‖² - 3h² + 1, h = obs 0 (PyBullet's rootz, -0.04 standing)"

    joints = ("rootx", "rootz", "rooty", "thigh", "leg", "foot")
    bullet_world = replace(PYBULLET_GYM_STADIUM, frames_at_origin=True)
    """pybullet-gym's stadium, with the link frames where its hopper file (`coordinate="global"`) put them."""
    max_obs_speed = 10.0
    """Observed velocities are clipped to ±this (`hopper.py:24`)."""

    def reward_terms(self, obs: torch.Tensor, act: torch.Tensor) -> dict[str, torch.Tensor]:
        h = obs[..., self.obs.height]
        return {
            "forward": obs[..., self.obs.vx],
            "ctrl": -0.1 * (act**2).sum(-1),
            "height": -3.0 * h**2,
            "alive": torch.ones_like(h),
        }
