"""The PyBullet backend: the same task models simulated by PyBullet, to cross-check what depends on the engine.

Install it with `pip install "mbrl-mujoco[pybullet]"`; PyBullet is imported only when this backend is built.

## How a task's MJCF reaches PyBullet

`pybullet.loadMJCF` understands a small subset of MJCF (bodies, hinge and slide joints, plane/sphere/capsule/
cylinder/box geoms, `<inertial>`) and silently ignores much of the rest: `<include>`, default classes beyond a
few attributes, actuators, sensors, joint `ref`, damping, stiffness and armature, and it warns about lights and
cameras. So the file it loads is not the task's XML as written but a flattened copy written from MuJoCo's
compiled model of that XML (`flat_mjcf`), which says everything PyBullet reads explicitly. The adaptations, each
a change of the LOADING, never of the task:

| MJCF feature                  | what PyBullet does with it          | what this backend does                                      |
| ----------------------------- | ----------------------------------- | ----------------------------------------------------------- |
| `<include>`, default classes  | ignored (defaults mostly)           | every attribute written out, as MuJoCo's compiler resolved it |
| angles in degrees, `euler`    | partly parsed                       | radians, quaternions only                                   |
| inertia from geoms            | own capsule formula (differs)       | MuJoCo's compiled mass, centre of mass, principal frame and inertia |
| joint `ref`                   | ignored: a joint reads 0 where the body is drawn | PyBullet joint position + `qpos0` = MuJoCo's qpos |
| joint anchor (`pos`) ≠ body origin | multi-joint bodies mis-chained | each body's frame moved to its hinge's anchor               |
| actuators (`motor`, gear)     | ignored                             | torque gear × ctrl on the joint, default velocity motors off |
| damping, stiffness            | ignored                             | −d q̇ − k (q − q_spring) applied as joint torque each physics step (explicit, like PyBullet's own joint damping) |
| armature                      | not expressible                     | emulated (see below)                                        |
| contype/conaffinity           | AND rule on group/mask              | MuJoCo's OR rule, same-body and parent-child filters, pair by pair |
| friction (max of the pair)    | product of the pair                 | each robot link gets max(own, world's), the world 1         |
| `jointlimitfrc` sensor        | none                                | the limit's generalised force over the last physics step (below) |
| lights, cameras, sites, materials | warnings / ignored              | left out                                                    |

Armature. PyBullet's multibody has no rotor inertia. It is emulated exactly for the free dynamics: before every
physics step the joint torques sent are τ' = c + M (M + A)⁻¹ (τ − c), with M PyBullet's joint-space mass matrix,
c its bias forces (gravity, Coriolis) and A = diag(armature), so PyBullet's M q̈ = τ' − c gives MuJoCo's
(M + A) q̈ = τ − c. Contact and joint-limit impulses, which PyBullet's solver computes inside the step, still see
M without A: on the hopper, cheetah and reacher the response to contacts and limits is that of lighter joints.

What stays an engine difference (and is what a cross-check measures): PyBullet integrates with semi-implicit
Euler where the task may ask for RK4; contacts and joint limits are PyBullet's hard, iteratively solved
constraints, not MuJoCo's soft ones (solref, solimp, limit margins are not translated); PyBullet's MJCF parser
reads positions and orientations in single precision (body frames agree with MuJoCo's to about 1e-8 m).

## The world

Where PyBullet's rules differ from MuJoCo's, a task's `bullet_world` (`tasks/base.py`, `BulletWorld`) says which
world it runs in. The default emulates MuJoCo's (friction as the larger of a pair, no joint-speed clamp, no link
damping, PyBullet's default solver): a cross-check between engines on one model. The paper walkers run in
pybullet-gym's own world instead, every setting its scene and robots made (`PYBULLET_GYM_STADIUM`): contact ERP
0.9, 5 solver iterations, one `stepSimulation` of the control period in `frame_skip` sub-steps under the torques
sent before it, the floor's friction 0.8 and restitution 0.5 and the links' 0.8 (Bullet multiplies), Bullet's
link damping 0.04 and joint-speed clamp 100, the cheetah's floor's rolling friction from the second reset, the
hopper's link frames at the world origin as pybullet-gym's file in global coordinates has them. Every world
starts each episode from its state as loaded (`saveState` / `restoreState`, as pybullet-gym's `reset` does), so no
contact is remembered from the episode before. One setting departs from pybullet-gym: contact pairs are sorted
(`deterministicOverlappingPairs`). Unsorted, Bullet's order of them depends on the process's memory, and a solver
of 5 iterations answers differently in another order, so pybullet-gym's own cheetah, run twice from the same
reset, parts from itself after 1 to 61 steps, and so did this backend between calls; sorted, a run is the same on
every call. Checked against trajectories recorded from pybullet-gym itself: tests/test_pybullet_gym_world.py.

Sensors. The only sensor a task declares is the double pendulum's `jointlimitfrc`. Its PyBullet equivalent is
the generalised constraint force on the joint's degree of freedom over the last physics step of the control
step, M q̈ + c − τ' (the joint limit is the only constraint on the slider), as a magnitude like MuJoCo's sensor;
MuJoCo's reading comes from the start of that same last physics step. After a reset or a `set_state` from
(qpos, qvel) alone it is 0.

## Copies, state and rollouts

One PyBullet client (`pybullet.DIRECT`, headless) per copy, so copies never touch one another and a copy steps the
same alone or beside others. A copy's state row is `[time | qpos (nq) | qvel (nv) | sensordata (nsensordata)]` in
MuJoCo's conventions (`StateLayout`); `state_row` builds one from (qpos, qvel). Without contacts a state row
restores a copy exactly. With contacts (hopper, cheetah) it does not quite: PyBullet keeps each contact's
persistent manifold (points found in earlier steps and their impulses, which warm-start the solver) inside the
engine, out of reach of its API, so a restored copy continues its trajectory close to, not bit for bit as, the
copy it was read from. `rollout` is a Python loop over the B sequences on one scratch client, each sequence from
the world as loaded (no contact remembered), so a rollout never depends on the one before: PyBullet has no
batched stepping, and planning through it (the oracle) costs a Python call per physics step.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import weakref
from dataclasses import dataclass
from typing import Sequence

import mujoco
import numpy as np

from mbrl_mujoco.sim.base import BatchedSim
from mbrl_mujoco.tasks import Task
from mbrl_mujoco.tasks.base import BulletWorld

INSTALL_HINT = 'the pybullet backend needs PyBullet: pip install "mbrl-mujoco[pybullet]" (or: pip install pybullet)'

_GEOM_TYPES = {  # MuJoCo geom type -> (MJCF name, number of size entries PyBullet reads)
    int(mujoco.mjtGeom.mjGEOM_PLANE): ("plane", 3),
    int(mujoco.mjtGeom.mjGEOM_SPHERE): ("sphere", 1),
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): ("capsule", 2),
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): ("cylinder", 2),
    int(mujoco.mjtGeom.mjGEOM_BOX): ("box", 3),
}
_JOINT_TYPES = {int(mujoco.mjtJoint.mjJNT_SLIDE): "slide", int(mujoco.mjtJoint.mjJNT_HINGE): "hinge"}


@contextlib.contextmanager
def _quiet_fds():
    """Silence file descriptors 1 and 2: PyBullet's C code prints its build time and `argv[0]=` there, below
    Python's sys.stdout, so only a descriptor-level redirect hides it."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def import_pybullet():
    """The pybullet module, imported quietly; ImportError with the install command when it is missing."""
    if "pybullet" in sys.modules and sys.modules["pybullet"] is not None:
        return sys.modules["pybullet"]
    try:
        with _quiet_fds():
            import pybullet
    except ImportError as err:
        raise ImportError(INSTALL_HINT) from err
    return pybullet


# ---------------------------------------------------------------------------------------------- the flattened file


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(values))


def _rotation(quat: np.ndarray) -> np.ndarray:
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


def flat_mjcf(model: mujoco.MjModel, frames_at_origin: bool = False) -> str:
    """An MJCF text that PyBullet's loader reads as MuJoCo compiled `model`: explicit attributes only, angles in
    radians, MuJoCo's inertials, each body's frame at its hinge's anchor (or, with `frames_at_origin`, at the world
    origin where the model is loaded, its joints away from it), joint ranges relative to `qpos0` (PyBullet
    ignores `ref`), no actuators, sensors, lights or materials. Collision masks are written as 1/1 here and set
    pair by pair after loading."""
    anchor = np.zeros((model.nbody, 3))  # each body's frame is moved to its hinge's anchor, in body coordinates
    hinges = np.zeros(model.nbody, dtype=int)
    for j in range(model.njnt):
        if int(model.jnt_type[j]) not in _JOINT_TYPES:
            raise ValueError(f"joint {model.joint(j).name!r}: the pybullet backend supports slide and hinge joints only")
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
            body = model.jnt_bodyid[j]
            hinges[body] += 1
            if hinges[body] > 1 and not np.allclose(model.jnt_pos[j], anchor[body]):
                raise ValueError(f"body {model.body(body).name!r} has hinges at different anchors, unsupported")
            anchor[body] = model.jnt_pos[j]
    if frames_at_origin:  # every link's frame at the world origin where loaded, its joints away from it
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        anchor = np.einsum("bji,bj->bi", data.xmat.reshape(-1, 3, 3), -data.xpos)

    lines = ['<mujoco model="flat">', '  <compiler angle="radian" inertiafromgeom="false"/>', "  <worldbody>"]

    def geoms(body: int, indent: str) -> None:
        for g in np.flatnonzero(model.geom_bodyid == body):
            if int(model.geom_type[g]) not in _GEOM_TYPES:
                raise ValueError(f"geom {model.geom(g).name!r}: type {model.geom_type[g]} is not supported by the pybullet backend")
            kind, n_size = _GEOM_TYPES[int(model.geom_type[g])]
            lines.append(
                f'{indent}<geom name="mj_geom_{g}" type="{kind}" size="{_fmt(model.geom_size[g][:n_size])}" '
                f'pos="{_fmt(model.geom_pos[g] - anchor[body])}" quat="{_fmt(model.geom_quat[g])}" '
                'contype="1" conaffinity="1"/>'
            )

    def body(b: int, indent: str) -> None:
        parent = model.body_parentid[b]
        pos = model.body_pos[b] + _rotation(model.body_quat[b]) @ anchor[b] - anchor[parent]
        lines.append(f'{indent}<body name="mj_body_{b}" pos="{_fmt(pos)}" quat="{_fmt(model.body_quat[b])}">')
        for j in np.flatnonzero(model.jnt_bodyid == b):
            limits = ' limited="false"'
            if model.jnt_limited[j]:
                limits = f' limited="true" range="{_fmt(model.jnt_range[j] - model.qpos0[model.jnt_qposadr[j]])}"'
            lines.append(
                f'{indent}  <joint name="mj_joint_{j}" type="{_JOINT_TYPES[int(model.jnt_type[j])]}" '
                f'axis="{_fmt(model.jnt_axis[j])}" pos="{_fmt(model.jnt_pos[j] - anchor[b])}"{limits}/>'
            )
        lines.append(
            f'{indent}  <inertial pos="{_fmt(model.body_ipos[b] - anchor[b])}" quat="{_fmt(model.body_iquat[b])}" '
            f'mass="{_fmt(model.body_mass[b])}" diaginertia="{_fmt(model.body_inertia[b])}"/>'
        )
        geoms(b, indent + "  ")
        for child in np.flatnonzero(model.body_parentid == b):
            if child != b:
                body(child, indent + "  ")
        lines.append(f"{indent}</body>")

    geoms(0, "    ")
    for child in np.flatnonzero(model.body_parentid == 0)[1:]:  # body 0 is its own parent
        body(child, "    ")
    lines += ["  </worldbody>", "</mujoco>", ""]
    return "\n".join(lines)


# ------------------------------------------------------------------------------------ what is read from MuJoCo once


@dataclass(frozen=True)
class StateLayout:
    """Where each block of a state row lies: `[time | qpos | qvel | sensordata]`."""

    time: int
    qpos: slice
    qvel: slice
    sensordata: slice
    size: int

    @classmethod
    def of(cls, model: mujoco.MjModel) -> StateLayout:
        nq, nv, ns = model.nq, model.nv, model.nsensordata
        return cls(0, slice(1, 1 + nq), slice(1 + nq, 1 + nq + nv), slice(1 + nq + nv, 1 + nq + nv + ns), 1 + nq + nv + ns)


class _Physics:
    """Everything about a task's model that the PyBullet copies need, read from MuJoCo's compiled model once."""

    def __init__(self, model: mujoco.MjModel, world: BulletWorld, frame_skip: int):
        self.model = model
        self.world = world
        self.frame_skip = frame_skip
        self.xml = flat_mjcf(model, world.frames_at_origin)
        self.timestep = float(model.opt.timestep)
        self.gravity = model.opt.gravity.copy()
        self.qpos0 = model.qpos0.copy()
        self.damping = model.dof_damping.copy()
        self.armature = model.dof_armature.copy()
        # a 1-dof joint's qpos and qvel addresses, its stiffness and spring reference, per dof
        self.dof_qpos = np.array([model.jnt_qposadr[model.dof_jntid[d]] for d in range(model.nv)])
        self.stiffness = model.jnt_stiffness[model.dof_jntid].copy()
        self.qpos_spring = model.qpos_spring[self.dof_qpos].copy()
        self.actuator_dof, self.gear = self._actuators(model)
        self.limit_sensors = self._sensors(model)
        self.collide = self._body_pairs(model)
        passive = self.damping.any() or self.stiffness.any() or self.armature.any() or self.limit_sensors
        if world.substeps and passive:
            raise ValueError(
                "a world of sub-steps (BulletWorld.substeps) cannot emulate joint damping, stiffness, armature or "
                "limit sensors, which need torques sent before every physics step; this model has some"
            )

    @staticmethod
    def _actuators(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
        for a in range(model.nu):
            name = model.actuator(a).name
            if (
                model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT
                or model.actuator_dyntype[a] != mujoco.mjtDyn.mjDYN_NONE
                or model.actuator_gaintype[a] != mujoco.mjtGain.mjGAIN_FIXED
                or model.actuator_biastype[a] != mujoco.mjtBias.mjBIAS_NONE
                or model.actuator_forcelimited[a]
            ):
                raise ValueError(f"actuator {name!r}: the pybullet backend supports plain joint motors only")
        dof = model.jnt_dofadr[model.actuator_trnid[:, 0]]
        return dof.copy(), model.actuator_gear[:, 0] * model.actuator_gainprm[:, 0]

    @staticmethod
    def _sensors(model: mujoco.MjModel) -> list[tuple[int, int]]:
        """(sensordata address, dof) of each `jointlimitfrc` sensor, the only kind a task declares."""
        sensors = []
        for s in range(model.nsensor):
            if model.sensor_type[s] != mujoco.mjtSensor.mjSENS_JOINTLIMITFRC:
                raise ValueError(
                    f"sensor {model.sensor(s).name!r}: the pybullet backend supports jointlimitfrc sensors only"
                )
            sensors.append((int(model.sensor_adr[s]), int(model.jnt_dofadr[model.sensor_objid[s]])))
        return sensors

    @staticmethod
    def _body_pairs(model: mujoco.MjModel) -> dict[tuple[int, int], bool]:
        """Whether MuJoCo lets a geom of body a touch a geom of body b, for a < b (world geoms are body 0)."""
        if model.npair or model.nexclude:
            raise ValueError("explicit contact pairs and excludes are not supported by the pybullet backend")
        filter_parent = not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT
        weld, parent = model.body_weldid, model.body_parentid
        pairs: dict[tuple[int, int], bool] = {}
        for g1 in range(model.ngeom):
            for g2 in range(g1 + 1, model.ngeom):
                b1, b2 = sorted((int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])))
                w1, w2 = weld[b1], weld[b2]
                masks = (model.geom_contype[g1] & model.geom_conaffinity[g2]) or (
                    model.geom_contype[g2] & model.geom_conaffinity[g1]
                )
                excluded = w1 == w2 or (
                    filter_parent and w1 != 0 and w2 != 0 and (w1 == weld[parent[w2]] or w2 == weld[parent[w1]])
                )
                pairs[(b1, b2)] = pairs.get((b1, b2), False) or bool(masks and not excluded)
        return pairs


# ------------------------------------------------------------------------------------------------ one PyBullet world


class _World:
    """One PyBullet client holding one copy of the task; its state mirrored in MuJoCo's conventions."""

    def __init__(self, pb, physics: _Physics):
        self.pb, self.phys = pb, physics
        model = physics.model
        with _quiet_fds():
            self.client = pb.connect(pb.DIRECT)
        if self.client < 0:
            raise RuntimeError("pybullet.connect(DIRECT) failed")
        cid = self.client
        world = physics.world
        pb.setGravity(*physics.gravity, physicsClientId=cid)
        substeps = physics.frame_skip if world.substeps else 0
        pb.setPhysicsEngineParameter(
            fixedTimeStep=physics.timestep * max(substeps, 1), numSubSteps=substeps, deterministicOverlappingPairs=1,
            physicsClientId=cid,
        )
        if world.solver_iterations is not None:
            pb.setPhysicsEngineParameter(numSolverIterations=world.solver_iterations, physicsClientId=cid)
        if world.contact_erp is not None:
            pb.setDefaultContactERP(world.contact_erp, physicsClientId=cid)
        with tempfile.TemporaryDirectory(prefix="mbrl_mujoco_pybullet_") as folder:
            path = os.path.join(folder, "model.xml")
            with open(path, "w") as f:
                f.write(physics.xml)
            flags = pb.URDF_USE_INERTIA_FROM_FILE | pb.URDF_USE_SELF_COLLISION
            with _quiet_fds():
                bodies = pb.loadMJCF(path, flags=flags, physicsClientId=cid)

        # MuJoCo ids from the flattened names: bodies are links "mj_body_<k>", world geoms bases "mj_geom_<k>"
        links: dict[int, tuple[int, int]] = {}
        joints: dict[int, tuple[int, int]] = {}
        self._world_geoms: list[tuple[int, int]] = []  # (PyBullet body, MuJoCo geom) of each world geom
        for body in bodies:
            base = pb.getBodyInfo(body, physicsClientId=cid)[0].decode()
            if base.startswith("mj_geom_"):
                self._world_geoms.append((body, int(base.removeprefix("mj_geom_"))))
            for j in range(pb.getNumJoints(body, physicsClientId=cid)):
                info = pb.getJointInfo(body, j, physicsClientId=cid)
                joint_name, link_name = info[1].decode(), info[12].decode()
                if joint_name.startswith("mj_joint_"):
                    joints[int(joint_name.removeprefix("mj_joint_"))] = (body, j)
                if link_name.startswith("mj_body_"):
                    links[int(link_name.removeprefix("mj_body_"))] = (body, j)
        if sorted(joints) != list(range(model.njnt)) or any(b not in links for b in range(1, model.nbody)):
            raise RuntimeError("PyBullet did not load every body and joint of the flattened model")
        self._configure(bodies, links)
        self._set_collisions(links)

        # per multibody: its joint indices and their MuJoCo dofs, in PyBullet's joint order
        self.groups: list[tuple[int, list[int], np.ndarray]] = []
        for body in sorted({b for b, _ in joints.values()}):
            members = sorted((j, idx) for idx, (b, j) in joints.items() if b == body)
            dofs = np.array([model.jnt_dofadr[idx] for _, idx in members])
            self.groups.append((body, [j for j, _ in members], dofs))
            # PyBullet's default joint motors hold every joint still; they are switched off
            pb.setJointMotorControlArray(
                body, [j for j, _ in members], pb.VELOCITY_CONTROL, forces=[0.0] * len(members), physicsClientId=cid
            )
        self.qpos = model.qpos0.copy()
        self.qvel = np.zeros(model.nv)
        self.sensordata = np.zeros(model.nsensordata)
        self.time = 0.0
        self._fresh = pb.saveState(physicsClientId=cid)  # the world as loaded: no contact remembered

    def begin(self, reset: int) -> None:
        """Start an episode, the world's `reset`-th (from 1): as loaded, no contact remembered (pybullet-gym
        restores its saved state at every reset), with the floor's rolling friction of that reset."""
        pb, cid = self.pb, self.client
        pb.restoreState(self._fresh, physicsClientId=cid)
        rolling, first = self.phys.world.floor_rolling
        rolling = rolling if reset >= first else 0.0
        for body, _ in self._world_geoms:
            pb.changeDynamics(body, -1, rollingFriction=rolling, spinningFriction=rolling, physicsClientId=cid)

    def _configure(self, bodies: Sequence[int], links: dict[int, tuple[int, int]]) -> None:
        pb, cid, model, world = self.pb, self.client, self.phys.model, self.phys.world
        friction = model.geom_friction[:, 0]
        damping = world.link_damping
        for body in bodies:  # the world's damping of link velocities, no sleeping
            pb.changeDynamics(body, -1, linearDamping=damping, angularDamping=damping, physicsClientId=cid)
            pb.changeDynamics(body, -1, activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING, physicsClientId=cid)
            for j in range(pb.getNumJoints(body, physicsClientId=cid)):
                pb.changeDynamics(
                    body, j, jointDamping=0.0, maxJointVelocity=world.max_joint_speed, lateralFriction=0.0,
                    physicsClientId=cid,
                )
        if world.friction is None:  # Bullet multiplies a pair's frictions, MuJoCo takes the larger: floor 1, links the max
            floor = 1.0
            top_world = max((friction[geom] for _, geom in self._world_geoms), default=0.0)
            link_friction = {b: float(max(friction[model.geom_bodyid == b].max(initial=0.0), top_world)) for b in links}
        else:
            floor = world.friction[0]
            link_friction = dict.fromkeys(links, world.friction[1])
        for body, _ in self._world_geoms:
            pb.changeDynamics(body, -1, lateralFriction=floor, restitution=world.floor_restitution, physicsClientId=cid)
        for b in range(1, model.nbody):
            body, link = links[b]
            pb.changeDynamics(
                body, link, mass=float(model.body_mass[b]), localInertiaDiagonal=model.body_inertia[b].tolist(),
                lateralFriction=link_friction[b], physicsClientId=cid,
            )

    def _set_collisions(self, links: dict[int, tuple[int, int]]) -> None:
        """Every pair of links with geoms collides exactly when MuJoCo lets their bodies' geoms collide."""
        pb, cid, model = self.pb, self.client, self.phys.model
        holders = [(b, links[b]) for b in range(1, model.nbody) if (model.geom_bodyid == b).any()]
        holders += [(0, (body, -1)) for body, _ in self._world_geoms]
        for i, (b1, (body1, link1)) in enumerate(holders):
            for b2, (body2, link2) in holders[i + 1 :]:
                enable = self.phys.collide.get(tuple(sorted((b1, b2))), False)
                pb.setCollisionFilterPair(body1, body2, link1, link2, int(enable), physicsClientId=cid)

    # ------------------------------------------------------------------------------------------- state

    def write(self, qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray, time: float) -> None:
        pb, cid, qpos0, dof_qpos = self.pb, self.client, self.phys.qpos0, self.phys.dof_qpos
        for body, indices, dofs in self.groups:
            for j, d in zip(indices, dofs):
                a = dof_qpos[d]
                pb.resetJointState(body, j, float(qpos[a] - qpos0[a]), float(qvel[d]), physicsClientId=cid)
        self.qpos[:], self.qvel[:], self.sensordata[:], self.time = qpos, qvel, sensordata, float(time)

    def engine_qpos(self) -> np.ndarray:
        """PyBullet's own joint positions `(nq)`, read from the engine, in MuJoCo's qpos order."""
        out = np.zeros(len(self.qpos))
        for body, indices, dofs in self.groups:
            states = self.pb.getJointStates(body, indices, physicsClientId=self.client)
            out[self.phys.dof_qpos[dofs]] = [s[0] for s in states]
        return out

    def _read(self) -> None:
        pb, cid, qpos0, dof_qpos = self.pb, self.client, self.phys.qpos0, self.phys.dof_qpos
        for body, indices, dofs in self.groups:
            states = pb.getJointStates(body, indices, physicsClientId=cid)
            a = dof_qpos[dofs]
            self.qpos[a] = [s[0] for s in states] + qpos0[a]
            self.qvel[dofs] = [s[1] for s in states]

    # ------------------------------------------------------------------------------------------- stepping

    def step(self, ctrl: np.ndarray) -> None:
        """One control step under controls `ctrl (nu)` (already clipped); the sensors after its last physics step."""
        phys = self.phys
        calls = 1 if phys.world.substeps else phys.frame_skip  # all sub-steps in one call, or a call per physics step
        for k in range(calls):
            force = np.zeros(len(self.qvel))
            np.add.at(force, phys.actuator_dof, phys.gear * ctrl)
            dof_q = self.qpos[phys.dof_qpos]
            force -= phys.damping * self.qvel + phys.stiffness * (dof_q - phys.qpos_spring)
            sensing = k == calls - 1 and bool(phys.limit_sensors)
            dynamics = [self._send(body, indices, dofs, force, sensing) for body, indices, dofs in self.groups]
            qvel_before = self.qvel.copy()
            self.pb.stepSimulation(physicsClientId=self.client)
            self._read()
            if sensing:
                self._sense(dynamics, qvel_before)
        self.time += phys.frame_skip * phys.timestep

    def _send(self, body: int, indices: list[int], dofs: np.ndarray, force: np.ndarray, sensing: bool):
        """Send the joint torques of one multibody (armature emulated); returns (M, c, τ') when needed later."""
        pb, cid = self.pb, self.client
        tau = force[dofs]
        armature = self.phys.armature[dofs]
        mass = bias = None
        if armature.any() or sensing:
            q = (self.qpos[self.phys.dof_qpos[dofs]] - self.phys.qpos0[self.phys.dof_qpos[dofs]]).tolist()
            qd = self.qvel[dofs].tolist()
            mass = np.array(pb.calculateMassMatrix(body, q, physicsClientId=cid))
            bias = np.array(pb.calculateInverseDynamics(body, q, qd, [0.0] * len(q), physicsClientId=cid))
            if armature.any():
                tau = bias + mass @ np.linalg.solve(mass + np.diag(armature), tau - bias)
        pb.setJointMotorControlArray(body, indices, pb.TORQUE_CONTROL, forces=tau.tolist(), physicsClientId=cid)
        return dofs, mass, bias, tau

    def _sense(self, dynamics, qvel_before: np.ndarray) -> None:
        for sensor_adr, dof in self.phys.limit_sensors:
            for dofs, mass, bias, tau in dynamics:
                where = np.flatnonzero(dofs == dof)
                if where.size:
                    accel = (self.qvel[dofs] - qvel_before[dofs]) / self.phys.timestep
                    generalised = mass @ accel + bias - tau  # M q̈ + c − τ': what the constraints supplied
                    self.sensordata[sensor_adr] = abs(generalised[where[0]])

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.pb.disconnect(physicsClientId=self.client)


# ----------------------------------------------------------------------------------------------------- the backend


class PybulletSim(BatchedSim):
    """S copies of `task` on PyBullet, with MujocoSim's interface and semantics (see the module docstring).

    `step()` sends gear × clipped ctrl (plus the joints' passive forces) as joint torques before each of
    `task.frame_skip` physics steps of the MJCF's timestep, so the control period is the task's `dt`, then applies
    `task.post_step`. Observations are `task.observation` of MuJoCo-convention qpos, qvel and sensordata.
    """

    def __init__(self, task: Task, n_copies: int):
        super().__init__(task, n_copies)
        self.pb = import_pybullet()
        self.physics = _Physics(task.model, task.bullet_world, int(task.frame_skip))
        self.layout = StateLayout.of(task.model)
        self.nstate = self.layout.size
        self._dt = float(task.dt)
        self._resets = 0  # the copies' resets so far (the world's reset number is this + 1)
        self._worlds = [_World(self.pb, self.physics) for _ in range(n_copies)]
        self._scratch: _World | None = None  # the rollout client, made on first use
        self._clients = list(self._worlds)  # every client to disconnect, the scratch one included once made
        self._finalizer = weakref.finalize(self, _close_all, self._clients)

    # ---------------------------------------------------------------- the S copies

    def reset(self, rngs: Sequence[np.random.Generator], episode: int | None = None) -> np.ndarray:
        if len(rngs) != self.n_copies:
            raise ValueError(f"reset needs one generator per copy ({self.n_copies}), got {len(rngs)}")
        if episode is not None and episode < 0:
            raise ValueError(f"episode must be an index from 0, got {episode}")
        starts = [self.task.reset_state(rng) for rng in rngs]  # drawn first, so a failing draw changes nothing
        self._resets = self._resets + 1 if episode is None else episode + 1
        sensors = np.zeros(self.task.model.nsensordata)
        for world, (qpos, qvel) in zip(self._worlds, starts):
            world.begin(self._resets)
            world.write(np.asarray(qpos, float), np.asarray(qvel, float), sensors, 0.0)
        return self.observation()

    def step(self, actions: np.ndarray) -> np.ndarray:
        actions = self.check_actions(actions, (self.n_copies,))
        for world, action in zip(self._worlds, actions):
            self._control_step(world, action)
        return self.observation()

    def observation(self) -> np.ndarray:
        return self.observe_copies(self._worlds)

    def get_state(self) -> np.ndarray:
        return np.stack([self._row(w) for w in self._worlds])

    def set_state(self, states: np.ndarray) -> np.ndarray:
        states = self.check_states(states, (self.n_copies,))
        for row, world in zip(states, self._worlds):
            self._write_row(world, row)
        return self.observation()

    def engine_qpos(self) -> np.ndarray:
        """Joint positions `(S × nq)` as PyBullet itself reports them: MuJoCo's qpos minus `qpos0`, because
        PyBullet ignores MJCF's `ref` (the hopper's rootz reads 0 standing where MuJoCo's reads 1.25)."""
        return np.stack([w.engine_qpos() for w in self._worlds])

    def state_row(self, qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray | None = None, time: float = 0.0) -> np.ndarray:
        """A state row `(nstate)` from MuJoCo-convention `qpos (nq)`, `qvel (nv)` (and `sensordata`, default 0)."""
        layout = self.layout
        row = np.zeros(self.nstate)
        row[layout.time] = time
        row[layout.qpos], row[layout.qvel] = qpos, qvel
        if sensordata is not None:
            row[layout.sensordata] = sensordata
        return row

    # ---------------------------------------------------------------- rollout

    def rollout(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Observations `(B × H × obs_dim)` after each control step from state rows `states (B × nstate)` under
        `actions (B × H × act_dim)`, clipped to the box; the copies are untouched. A Python loop over B on one
        scratch client (PyBullet has no batched stepping)."""
        states, actions = self.check_rollout(states, actions)
        batch, horizon = actions.shape[:2]
        if self._scratch is None:
            self._scratch = _World(self.pb, self.physics)
            self._clients.append(self._scratch)
        world = self._scratch
        qpos = np.empty((batch, horizon, self.task.model.nq))
        qvel = np.empty((batch, horizon, self.task.model.nv))
        sensordata = np.empty((batch, horizon, self.task.model.nsensordata))
        for b in range(batch):
            world.begin(max(self._resets, 1))  # each sequence from a world that remembers no contact
            self._write_row(world, states[b])
            for t in range(horizon):
                self._control_step(world, actions[b, t])
                qpos[b, t], qvel[b, t], sensordata[b, t] = world.qpos, world.qvel, world.sensordata
        return np.asarray(self.task.observation(qpos, qvel, sensordata), dtype=np.float64).reshape(
            batch, horizon, self.task.obs_dim
        )

    def close(self) -> None:
        """Disconnect every PyBullet client of this simulator."""
        self._finalizer()

    # ---------------------------------------------------------------- helpers

    def _control_step(self, world: _World, action: np.ndarray) -> None:
        world.step(action)
        if self.task.post_step is not None:
            self.task.post_step(world.qpos, world.qvel, self._dt)
            world.write(world.qpos.copy(), world.qvel.copy(), world.sensordata.copy(), world.time)

    def _row(self, world: _World) -> np.ndarray:
        return self.state_row(world.qpos, world.qvel, world.sensordata, world.time)

    def _write_row(self, world: _World, row: np.ndarray) -> None:
        layout = self.layout
        world.write(row[layout.qpos], row[layout.qvel], row[layout.sensordata], row[layout.time])


def _close_all(worlds: list[_World]) -> None:
    for world in worlds:
        world.close()
