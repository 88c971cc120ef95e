"""What the loop reports to its observers (store writer, rerun recorder, progress bar); the loop imports none of them.

All arrays carry the seed axis S first and are numpy float64 on the host.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:  # annotations only: the command line imports this module while it parses
    import numpy as np


@dataclass(frozen=True)
class Plan:
    """What the planner chose for each seed, and what it believed would happen.

    `actions (S × H × act_dim)`, `predicted (S × H × obs_dim)` the model's predicted observations after each action,
    `epistemic` the same shape or None, `planned_return (S,)`. The candidates are the other sequences the planner
    shows beside its choice (random shooting's runners-up, CEM's best of its last population), with a K axis after
    S: `candidate_actions (S × K × H × act_dim)`, `candidate_predicted (S × K × H × obs_dim)`,
    `candidate_returns (S × K)`.
    """

    actions: np.ndarray
    predicted: np.ndarray
    epistemic: np.ndarray | None
    planned_return: np.ndarray
    candidate_actions: np.ndarray
    candidate_predicted: np.ndarray
    candidate_returns: np.ndarray


@dataclass(frozen=True)
class StepEvent:
    """One control step of all seeds: `obs` before the step, `action` taken, `reward` r(obs, action), `next_obs`.

    `plan` is None in the random first episode. `explored (S,)` marks seeds whose action came from exploration.
    `physics (S × nstate)` is the simulator state after the step (for 3D recordings).
    """

    episode: int
    step: int
    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    explored: np.ndarray
    plan: Plan | None
    physics: np.ndarray


@dataclass(frozen=True)
class EpisodeEvent:
    """One finished episode of all seeds.

    `returns (S,)` the sum of the paper's rewards; `diagnostics` name → `(S,)` (the model's prediction errors on this
    episode before training on it; NaN where not defined); `timing` name → seconds spent in planning, training and
    simulation during this episode (shared by the seeds, which run in lockstep). `replayed`: an episode of an
    earlier run reported again from its checkpoint (with its original timing), not one just run. `checkpoint`:
    (name, episodes, SHA-256) of the checkpoint saved after this episode, which a store records with it.
    """

    episode: int
    returns: np.ndarray
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    timing: dict[str, float] = field(default_factory=dict)
    replayed: bool = False
    checkpoint: tuple[str, int, str] | None = None


class Observer(Protocol):
    """Anything the loop reports to. Every method is optional in practice: see `BaseObserver`."""

    def on_run_start(self, config: dict[str, Any], seeds: list[int]) -> None: ...

    def on_step(self, event: StepEvent) -> None: ...

    def on_episode(self, event: EpisodeEvent) -> None: ...

    def on_run_end(self, error: BaseException | None) -> None: ...


class BaseObserver:
    """An observer that ignores everything; subclasses override what they need."""

    wants_steps = False
    """Whether `on_step` should be called; the loop builds no StepEvent when no observer wants one."""

    def on_run_start(self, config: dict[str, Any], seeds: list[int]) -> None:
        pass

    def on_step(self, event: StepEvent) -> None:
        pass

    def on_episode(self, event: EpisodeEvent) -> None:
        pass

    def on_run_end(self, error: BaseException | None) -> None:
        pass
