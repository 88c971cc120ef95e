"""Half cheetah, the paper's variant: pybullet-gym's HalfCheetahMuJoCoEnv-v0 (PyBullet loading pybullet-gym's MJCF),
on MuJoCo."""

from __future__ import annotations

from dataclasses import replace

import torch

from mbrl_mujoco.tasks.base import PYBULLET_GYM_STADIUM
from mbrl_mujoco.tasks.walker_paper import PaperWalker
from mbrl_mujoco.tasks.half_cheetah import HalfCheetah



class HalfCheetahPaper(PaperWalker):
    """The half cheetah the paper ran (`HalfCheetahMuJoCoEnv-v0`), rebuilt on MuJoCo (`half_cheetah_paper.xml`).

    Sources: benelot/pybullet-gym at bc68201 (files below relative to `pybulletgym/envs/`), read, and PyBullet 3.2.7
    run here on pybullet-gym's own code and file (its env classes driven through a small gym shim), with
    `getJointInfo`, `getDynamicsInfo`, `getLinkState` and stepping. "Measured" means that run.

    ## Observation (17): pybullet-gym's `HalfCheetah.calc_state`, qpos[1:] then qvel

    | index | name          | meaning                                                   | unit  |
    | ----- | ------------- | --------------------------------------------------------- | ----- |
    | 0     | `z`           | rootz: torso height change from its start at 0.7 m        | m     |
    | 1     | `pitch`       | rooty, the torso angle                                    | rad   |
    | 2–7   | `bthigh` … `ffoot` | the six leg joint angles, back then front              | rad   |
    | 8     | `vx`          | rootx velocity ẋ of the torso's middle                    | m/s   |
    | 9     | `vz`          | rootz velocity                                            | m/s   |
    | 10    | `pitch_dot`   | rooty velocity                                            | rad/s |
    | 11–16 | `<joint>_dot` | the six leg joint velocities                              | rad/s |

    `calc_state` (`mujoco/robots/locomotors/half_cheetah.py:18-25`) reads `getJointState` of every joint in
    `ordered_joints`, root joints included (`add_ignored_joints=True`, half_cheetah.py:14), positions [1:] and
    velocities unclipped, as float32. The root joints sit at the torso's middle (`pos="0 0 0"` in local
    coordinates) and read 0 where loaded (no `ref` in the file; PyBullet would ignore one).

    ## Action (6)

    | index | name     | torque per unit of a | box     |
    | ----- | -------- | -------------------- | ------- |
    | 0     | `bthigh` | 120 N·m              | [−1, 1] |
    | 1     | `bshin`  | 90 N·m               | [−1, 1] |
    | 2     | `bfoot`  | 60 N·m               | [−1, 1] |
    | 3     | `fthigh` | 140 N·m (not 120)    | [−1, 1] |
    | 4     | `fshin`  | 60 N·m               | [−1, 1] |
    | 5     | `ffoot`  | 30 N·m               | [−1, 1] |

    Torque = power · power_coef · clip(a, −1, 1) with power 1 (half_cheetah.py:13) and the coefficients set in
    `HalfCheetah.robot_specific_reset` (half_cheetah.py:49-54; fthigh's is 140, where the MJCF's gear is 120; the
    MJCF's gears are never read). Measured: a = (2, −0.5, 0.25, −3, 0.7, 1) sends (120, −45, 15, −140, 42, 30).

    ## Reward (the paper's Table 3, on this layout)

    r(s, a) = ẋ − 0.1‖a‖², ẋ = observation 8. Terms: `forward` = ẋ, `ctrl` = −0.1‖a‖². No early termination
    (pybullet-gym's `done` is always False, half_cheetah_env.py:20); 500 steps, 100 episodes (Table 2).

    ## Reset

    Every joint, root joints included, at U(−0.1, 0.1), every velocity 0 (`WalkerBase.robot_specific_reset`,
    `walker_base.py:14-17`). qpos is drawn as one `uniform` call of 9 numbers. The front foot (range −3.1..−0.3)
    always starts outside its range (see the notes).

    ## Physics (`half_cheetah_paper.xml`)

    | parameter | value | source |
    | --------- | ----- | ------ |
    | control period | 0.0165 s = 4 × 0.0165/4 | `walker_base_env.py:17`, `roboschool/scenes/scene_bases.py:70-76`; measured `getPhysicsEngineParameters` (fixedTimeStep 0.0165, numSubSteps 4) |
    | gravity | 9.8 | `scene_bases.py:72`, measured (the MJCF's 9.81 is not read) |
    | masses, kg | torso 9.457333, bthigh 2.335527, bshin 2.402003, bfoot 10, fthigh 2.175984, fshin 1.817013, ffoot 10 (38.19 in all) | measured `getDynamicsInfo`: density 1000 × volume, `settotalmass="14"` ignored, the feet's `<inertial mass="10"/>` (pybullet-gym's `half_cheetah.xml`) |
    | centres of mass | at each body's origin (its joint) | measured: the loader shifts the inertial frame only for `fromto` capsules (`BulletMJCFImporter::parseBody`) |
    | inertias | PyBullet's bounding-box approximation | measured `getDynamicsInfo` (torso 0.118510, 1.564635, 1.492756) |
    | joint damping, armature, stiffness | none: the legs are not springs | measured `getJointInfo` damping 0; the loader parses none of them |
    | joint limits | bthigh [−0.52, 1.05], bshin [±0.785], bfoot [−0.4, 0.785], fthigh [−1.5, 0.8], fshin [−1.2, 1.1], ffoot [−3.1, −0.3] | measured `getJointInfo` (pybullet-gym's file, not gymnasium's); hard `btMultiBodyJointLimitConstraint`s, measured |
    | friction | 0.64 = 0.8 (links) × 0.8 (floor) | links: the MJCF's `friction="0.8 .1 .1"`; floor `scenes/stadium.py:33`; Bullet multiplies |
    | rolling, spinning friction | 0.08 = 0.1 (floor) × 0.8 (links) | see the notes |
    | restitution | 0 = 0 (links) × 0.5 (floor) | measured |
    | self-collision | none | every geom `conaffinity="0"`; PyBullet's OR rule on contype/conaffinity like MuJoCo's |

    ## Notes

    - `HalfCheetah.robot_specific_reset` (half_cheetah.py:46-47) means to give every part lateral friction 0.8,
      spinning and rolling friction 0.1 and restitution 0.5, but it passes `part.bodyIndex`, the index into the
      loaded tuple (0), as the body id: body 0 is the floor, loaded first. So the robot's links keep the loader's
      values (measured: lateral 0.8, spinning, rolling and restitution 0), and the floor gets spinning and rolling
      0.1 from the second reset on, when pybullet-gym's `reset` has added the floor to the parts (measured:
      0 in episode 1, 0.1 from episode 2). Bullet combines rolling friction as r0·f1 + r1·f0 = 0.1 · 0.8 = 0.08, so
      every episode but the first (the random one) had rolling and spinning friction 0.08; this model has 0.08 in
      every episode.
    - The front foot starts at U(−0.1, 0.1), 0.2–0.4 rad above its upper limit −0.3. PyBullet leaves a joint more
      than 0.04 rad past its limit where it is, blocked outward but never pushed back (Bullet's split-impulse
      branch, whose position correction multibody limits never apply; measured), until it moves inside (measured:
      within 2–4 steps under random actions). MuJoCo pushes it inside within a few steps. Not expressible in MuJoCo.
    - Contacts and limits: Bullet's are hard. MuJoCo's limits are made stiff (`solref` of two timesteps), its
      contacts as the hopper's (`contacts`: `erp` by default, which throws a foot reset inside the floor out as
      contact ERP 0.9 does; `stiff`, the earlier law). Free flight away from limits agrees with PyBullet to 1e-6
      (tests/test_tasks_paper_locomotion.py); contacts differ as two engines' do.
    - Not reproduced on MuJoCo (the pybullet backend runs them: pybullet-gym's world, `bullet_world`): Bullet's
      default link damping, which pybullet-gym leaves on (each link −0.04·m·(1 + |v|)·v and −0.04·I·(1 + |ω|)·ω;
      `btMultiBody.cpp`, measured); Bullet's clamp of joint speeds at 100 after constraint impulses (never
      reached); the floor's rolling friction 0 in the first episode; float32 observations.
    - Random-policy returns over 200 episodes of 500 steps: benchmarks/walkers_world.py, on both engines.
    """

    name = "half_cheetah"
    variant = "paper"
    xml_file = "half_cheetah_paper.xml"
    gym_id = "mbrl_mujoco/HalfCheetahPaper-v0"
    obs_names = HalfCheetah.obs_names
    frame_skip = 4
    horizon = HalfCheetah.horizon
    episodes = HalfCheetah.episodes
    reward_formula = "ẋ - 0.1‖a‖²"

    joints = ("rootx", "rootz", "rooty", "bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot")
    bullet_world = replace(PYBULLET_GYM_STADIUM, floor_rolling=(0.1, 2))
    """pybullet-gym's stadium, with the floor's rolling and spinning friction 0.1 from the second reset on (see the
    notes)."""

    def reward_terms(self, obs: torch.Tensor, act: torch.Tensor) -> dict[str, torch.Tensor]:
        return {
            "forward": obs[..., self.obs.vx],
            "ctrl": -0.1 * (act**2).sum(-1),
        }
