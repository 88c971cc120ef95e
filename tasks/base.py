"""The task protocol: a MuJoCo model file, its observation layout, the paper's reward, and its resets."""

from __future__ import annotations

import abc
import inspect
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Callable, ClassVar

import mujoco
import numpy as np
import torch


@dataclass(frozen=True)
class ObsLayout:
    """Named observation indices, resolved once: `layout.vx` is the column of the forward velocity."""

    names: tuple[str, ...]
    _index: dict[str, int] = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "_index", {name: i for i, name in enumerate(self.names)})

    def __getattr__(self, name: str) -> int:
        if name.startswith("_"):  # _index itself, before __post_init__ (copy, pickle)
            raise AttributeError(name)
        try:
            return self._index[name]
        except KeyError:
            raise AttributeError(f"observation has no dimension {name!r}; it has {self.names}") from None

    def __len__(self) -> int:
        return len(self.names)


@dataclass(frozen=True)
class BulletWorld:
    """The PyBullet world a task runs in on the pybullet backend: engine and contact settings. The default emulates
    MuJoCo's rules where PyBullet's differ (friction as the larger of the pair, no speed clamp), the world of a
    cross-check between engines; a paper variant whose original environment ran on PyBullet sets what that
    environment set (`PYBULLET_GYM_STADIUM`)."""

    link_damping: float = 0.0
    """Bullet's linear and angular damping of every link (its default is 0.04)."""
    contact_erp: float | None = None
    """Error reduction of contacts per physics step (`setDefaultContactERP`); None: PyBullet's default (0.2)."""
    solver_iterations: int | None = None
    """Iterations of Bullet's constraint solver per physics step; None: PyBullet's default (50)."""
    substeps: bool = False
    """True: one `stepSimulation` per control step, made of `frame_skip` sub-steps, under the torques sent before
    it (`fixedTimeStep` = dt, `numSubSteps` = frame_skip). False: one call per physics step, with the joints'
    passive forces and the armature's correction sent before each; only then can those be emulated."""
    max_joint_speed: float = 1e4
    """Bullet clamps joint speeds at this after each step (its default is 100; MuJoCo clamps none)."""
    friction: tuple[float, float] | None = None
    """(floor, links) lateral friction, combined by Bullet's product; None: MuJoCo's geom frictions, with the
    larger of a pair emulated (each link gets max(its own, the floor's), the floor 1)."""
    floor_restitution: float = 0.0
    """The floor's restitution (Bullet combines the pair's by their product)."""
    floor_rolling: tuple[float, int] = (0.0, 1)
    """(rolling and spinning friction of the floor, the reset from which it holds, counted from 1)."""
    frames_at_origin: bool = False
    """Each link's frame at the world origin where loaded, as PyBullet's loader places them for a file in MJCF's
    global coordinates (pybullet-gym's hopper); False: at its hinge. It changes when contacts are found (Bullet
    most likely scales a link's contact threshold by its shape's reach from its frame): measured on the hopper,
    a launched reset's first step agrees with pybullet-gym's to 1e-7 with the frames at the origin, 3e-5 without."""


PYBULLET_GYM_STADIUM = BulletWorld(
    link_damping=0.04, contact_erp=0.9, solver_iterations=5, substeps=True, max_joint_speed=100.0,
    friction=(0.8, 0.8), floor_restitution=0.5,
)
"""pybullet-gym's walkers' world (benelot/pybullet-gym bc68201, `envs/`): `World.clean_everything`
(roboschool/scenes/scene_bases.py) sets contact ERP 0.9, 5 solver iterations and 4 sub-steps of 0.0165/4 in one
0.0165 s step; `StadiumScene` gives the floor lateral friction 0.8 and restitution 0.5; the links keep the MJCF's
friction 0.8, restitution 0 and Bullet's default link damping and joint-speed clamp (measured with
`getDynamicsInfo` and `getPhysicsEngineParameters` on PyBullet 3.2.7)."""


class Task(abc.ABC):
    """One benchmark task. Subclasses set the class variables and implement the abstract methods.

    Everything here is batched over any leading dimensions, so the same code serves one MjData,
    S simulator copies, and S × N × H predicted states.
    """

    name: ClassVar[str]
    variant: ClassVar[str] = "gymnasium"
    """Which environment the task rebuilds: 'gymnasium' (v5 / Pendulum-v1) or 'paper' (what the paper ran)."""
    xml_file: ClassVar[str]
    gym_id: ClassVar[str | None] = None
    """Gymnasium id under which the task is registered, e.g. 'mbrl_mujoco/Pendulum-v0'; None for a task from
    outside the package (a plugin), which `gym_envs` does not register (`TaskEnv(task)` serves it all the same)."""
    obs_names: ClassVar[tuple[str, ...]]
    """One name per observation entry, in order (the docstring's table): `obs_dim` counts them and `obs.<name>` is
    an entry's index, so each must be an identifier not starting with '_' (`mbrl_mujoco.testing.check_task`)."""
    frame_skip: ClassVar[int]
    """Physics steps per control step: dt = timestep × frame_skip."""
    horizon: ClassVar[int]
    """Steps per episode (the paper's Table 2)."""
    episodes: ClassVar[int]
    """Episodes per run, the first one random (the paper's Table 2)."""
    reward_formula: ClassVar[str]
    """The paper's Table 3 formula, as text."""
    bullet_world: ClassVar[BulletWorld] = BulletWorld()
    """The world of the pybullet backend: the default emulates MuJoCo's rules; a paper variant sets its original
    environment's (the cart-poles only its link damping 0.04, which their MJCF's drag spheres reproduce)."""
    faithful_backend: ClassVar[str] = "mujoco"
    """The backend whose world is the environment this variant rebuilds, where its faithful cells run (`table
    --backend faithful`): MuJoCo for Gymnasium's tasks and the paper's pendulums and reacher, PyBullet for the
    paper's walkers (pybullet-gym's world, which no MuJoCo setting reproduces: docs/tasks.md)."""
    model_width: ClassVar[tuple[int, int]] = (2, 200)
    """(layers, width) of every NN model on this task in the paper profile, for a task outside the paper's Table 4
    (a plugin); the paper's tasks take theirs from the NN classes' `paper_hidden` (Table 4)."""
    post_step: ClassVar[Callable[[np.ndarray, np.ndarray, float], None] | None] = None
    """Optional in-place correction of (qpos, qvel) after each control step, given dt (the pendulum's speed clip)."""

    @property
    def xml_path(self) -> Path:
        """The MJCF `xml_file`, beside the module of the class that names it (a plugin task's beside its own code)."""
        owner = next(cls for cls in type(self).__mro__ if "xml_file" in vars(cls))
        return Path(inspect.getfile(owner)).with_name(self.xml_file)

    @cached_property
    def model(self) -> mujoco.MjModel:
        """The model loaded from `xml_path`."""
        return mujoco.MjModel.from_xml_path(str(self.xml_path))

    @cached_property
    def obs(self) -> ObsLayout:
        return ObsLayout(self.obs_names)

    @property
    def obs_dim(self) -> int:
        return len(self.obs_names)

    @property
    def act_dim(self) -> int:
        return self.model.nu

    @property
    def act_low(self) -> np.ndarray:
        return self.model.actuator_ctrlrange[:, 0].copy()

    @property
    def act_high(self) -> np.ndarray:
        return self.model.actuator_ctrlrange[:, 1].copy()

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep) * self.frame_skip

    @abc.abstractmethod
    def observation(self, qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray) -> np.ndarray:
        """Observation `[..., obs_dim]` from `qpos [..., nq]`, `qvel [..., nv]`, `sensordata [..., nsensordata]`."""

    @abc.abstractmethod
    def reset_state(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Initial `(qpos [nq], qvel [nv])` drawn from the task's reset distribution."""

    @abc.abstractmethod
    def reward_terms(self, obs: torch.Tensor, act: torch.Tensor) -> dict[str, torch.Tensor]:
        """The paper's reward, term by term, each `[...]` for `obs [..., obs_dim]`, `act [..., act_dim]`."""

    def reward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """The paper's Table 3 reward r(s_t, a_t), `[...]`: the sum of `reward_terms`, in their order."""
        first, *rest = self.reward_terms(obs, act).values()
        return sum(rest, first)  # from the first term, not from 0: one pass less at every plan

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, variant={self.variant!r})"
