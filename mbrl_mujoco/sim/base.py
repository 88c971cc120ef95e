"""The batched simulator interface: S independent copies of one task, stepped together."""

from __future__ import annotations

import abc
from typing import Sequence

import numpy as np

from mbrl_mujoco.tasks import Task


class BatchedSim(abc.ABC):
    """S copies of `task`. Arrays carry the copy axis first: observations `(S × obs_dim)`, actions `(S × act_dim)`.

    Actions are validated (shape, finiteness) before they reach the engine and clipped to the task's action box,
    as the paper's planner assumes. A rejected call leaves every copy as it was.
    """

    def __init__(self, task: Task, n_copies: int):
        if n_copies < 1:
            raise ValueError(f"n_copies must be at least 1, got {n_copies}")
        self.task = task
        self.n_copies = n_copies

    @abc.abstractmethod
    def reset(self, rngs: Sequence[np.random.Generator], episode: int | None = None) -> np.ndarray:
        """Draw each copy's initial state from its own generator; returns observations `(S × obs_dim)`. `episode`,
        the episode's index in its run (from 0), matters only to a world that changes between resets (the PyBullet
        half cheetah's floor); None counts this simulator's resets instead."""

    @abc.abstractmethod
    def step(self, actions: np.ndarray) -> np.ndarray:
        """Advance every copy by one control step under `actions (S × act_dim)`; returns observations."""

    @abc.abstractmethod
    def observation(self) -> np.ndarray:
        """Current observations `(S × obs_dim)`."""

    @abc.abstractmethod
    def get_state(self) -> np.ndarray:
        """Full physics state of each copy `(S × nstate)`."""

    @abc.abstractmethod
    def set_state(self, states: np.ndarray) -> np.ndarray:
        """Set each copy's full physics state `(S × nstate)`; returns observations."""

    @abc.abstractmethod
    def rollout(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Observations `(B × H × obs_dim)` after each of H control steps from `states (B × nstate)` under
        `actions (B × H × act_dim)`. Leaves the S copies untouched."""

    def observe_copies(self, copies: Sequence) -> np.ndarray:
        """Observations `(S × obs_dim)` of `copies`, each exposing MuJoCo-convention `qpos`, `qvel`, `sensordata`."""
        qpos = np.stack([c.qpos for c in copies])
        qvel = np.stack([c.qvel for c in copies])
        sensordata = np.stack([c.sensordata for c in copies])
        return np.asarray(self.task.observation(qpos, qvel, sensordata), dtype=np.float64)

    def close(self) -> None:
        """Release the engine's resources (a thread pool, PyBullet clients); a no-op where it holds none."""

    def __enter__(self) -> BatchedSim:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def check_states(self, states: np.ndarray, leading: tuple[int, ...] | None = None) -> np.ndarray:
        """Validated float64 state rows `(B × nstate)`; `leading` fixes B when given. A backend sets
        `self.nstate`, the length of its state rows."""
        states = np.asarray(states, dtype=np.float64)
        if states.ndim != 2 or states.shape[1] != self.nstate or (leading is not None and states.shape[:1] != leading):
            rows = "B" if leading is None else leading[0]
            raise ValueError(f"states must have shape ({rows}, {self.nstate}) (rows × nstate), got {states.shape}")
        if not np.isfinite(states).all():
            raise ValueError("states contain NaN or infinite values; they must be finite")
        return states

    def check_actions(self, actions: np.ndarray, leading: tuple[int, ...]) -> np.ndarray:
        """Validated float64 actions of shape `leading + (act_dim,)`, clipped to the action box."""
        actions = np.asarray(actions, dtype=np.float64)
        expected = (*leading, self.task.act_dim)
        if actions.shape != expected:
            raise ValueError(f"actions must have shape {expected} (copies × act_dim), got {actions.shape}")
        if not np.isfinite(actions).all():
            raise ValueError("actions contain NaN or infinite values; they must be finite")
        return np.clip(actions, self.task.act_low, self.task.act_high)

    def check_rollout(self, states: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Validated `rollout` arguments: state rows `(B × nstate)` and clipped actions `(B × H × act_dim)`."""
        states = self.check_states(states)
        if np.ndim(actions) != 3:
            raise ValueError(f"actions must have shape (B, H, {self.task.act_dim}), got {np.shape(actions)}")
        return states, self.check_actions(actions, (states.shape[0], np.shape(actions)[1]))
