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
    bullet_link_damping: ClassVar[float] = 0.0
    """Bullet's linear and angular damping of every link on the PyBullet backend: 0 for models whose MuJoCo
    physics has none; Bullet's default 0.04 for a paper variant whose MuJoCo model reproduces that damping (which
    pybullet-gym left on)."""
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
