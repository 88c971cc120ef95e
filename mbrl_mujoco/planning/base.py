"""The planner protocol and its registry: built-in planners, entry-point plugins and `module:Name` classes.

A planner sees the task's reward, the dynamics model and each seed's planner stream; never the simulator. Before
each plan the loop tells the model the simulator's true state (`DynamicsModel.observe_state`), which only the
oracle reads, so a planner treats the oracle as any other model.
"""

from __future__ import annotations

import abc
from typing import ClassVar, Sequence

import numpy as np
import torch

from mbrl_mujoco import plugins
from mbrl_mujoco.config import PlannerConfig
from mbrl_mujoco.events import Plan
from mbrl_mujoco.models.base import DynamicsModel
from mbrl_mujoco.planning.exploration import epistemic_variance
from mbrl_mujoco.tasks import Task

ENTRY_POINTS = "mbrl_mujoco.planners"
"""The entry-point group through which a package adds its own planners (name = "module:Class")."""


def score(task: Task, obs: torch.Tensor, actions: torch.Tensor, predicted: torch.Tensor) -> torch.Tensor:
    """J = Σ_{t<H} r(s_t, a_t) per sequence, `(S × N)`, for `obs (S × obs_dim)`, `actions (S × N × H × act_dim)` and
    `predicted (S × N × H × obs_dim)` (entry t the state after action t): s_0 is the current observation, s_t for
    t ≥ 1 the predicted one; the state after the last action has no action to be scored with."""
    s, n = actions.shape[:2]
    first = obs[:, None, None, :].expand(s, n, 1, obs.shape[-1])
    states = torch.cat([first, predicted[:, :, :-1]], dim=2)
    return task.reward(states, actions).sum(dim=-1)


def host(x: torch.Tensor) -> np.ndarray:
    return x.detach().to("cpu", torch.float64).numpy()


def best(k: int, actions: torch.Tensor, predicted: torch.Tensor, returns: torch.Tensor):
    """The `k` best of scored sequences (`actions (S × N × H × act)`, `predicted`, `returns (S × N)`), best first."""
    top_returns, top = returns.topk(k, dim=1)  # sorted
    return (torch.take_along_dim(actions, top[:, :, None, None], dim=1),
            torch.take_along_dim(predicted, top[:, :, None, None], dim=1), top_returns)


class Planner(abc.ABC):
    """The planner of one cell: from the current observations of S seeds, the action sequence each should follow.

    `settings` names the `PlannerConfig` fields the class reads (beyond the shared N, H and K); `--set planner.<f>`
    of another planner's field is refused, as for models. `generators[k]` is seed k's planner stream: a planner
    draws from it alone, so seed k plans the same beside other seeds as alone.
    """

    settings: ClassVar[tuple[str, ...]] = ()

    def __init__(self, task: Task, model: DynamicsModel, config: PlannerConfig, generators: Sequence[torch.Generator]):
        if len(generators) != model.n_seeds:
            raise ValueError(f"need one planner generator per seed ({model.n_seeds}), got {len(generators)}")
        self.task, self.model, self.config = task, model, config
        self.generators = list(generators)
        self.low = torch.as_tensor(task.act_low, device=model.device, dtype=model.dtype)
        self.high = torch.as_tensor(task.act_high, device=model.device, dtype=model.dtype)

    def reset(self) -> None:
        """A new episode begins (a planner that warm-starts from its last plan forgets it); a no-op by default."""

    @property
    def model_calls(self) -> int:
        """Sequences imagined per plan (N × iterations): what two planners compared at equal cost share."""
        return self.config.n_sequences

    @classmethod
    def rounds(cls, config: PlannerConfig) -> int:
        """Model rollouts per plan, among which the N sequences are shared (one for random shooting): each pays
        the rollout's fixed cost, for `profiles.cost_estimate`."""
        return 1

    @abc.abstractmethod
    def __call__(self, obs: torch.Tensor, *, uncertainty: bool = True) -> Plan:
        """Plan from `obs (S × obs_dim)` (model device and dtype). `uncertainty=False` skips the epistemic variance
        along the chosen sequence (Plan.epistemic is then None), for callers that do not look at it."""

    @classmethod
    def check_config(cls, config: PlannerConfig) -> None:
        """Raise ValueError naming the setting when `config` cannot drive this planner (checked before any work)."""

    def plan_of(self, obs: torch.Tensor, actions: torch.Tensor, predicted: torch.Tensor, returns: torch.Tensor,
                *, uncertainty: bool) -> Plan:
        """The Plan of scored sequences `actions (S × M × H × act)`, `predicted (S × M × H × obs)`, `returns (S × M)`
        ordered by the planner: entry 0 the chosen one, the next `n_runners_up` the candidates it shows beside it."""
        k = self.config.n_runners_up + 1
        epistemic = self.epistemic_along(obs, actions[:, 0], predicted[:, 0]) if uncertainty else None
        actions, predicted, returns = (host(x[:, :k]) for x in (actions, predicted, returns))
        return Plan(  # one copy to the host per tensor, then views of it
            actions=actions[:, 0],
            predicted=predicted[:, 0],
            epistemic=None if epistemic is None else host(epistemic),
            planned_return=returns[:, 0],
            candidate_actions=actions[:, 1:],
            candidate_predicted=predicted[:, 1:],
            candidate_returns=returns[:, 1:],
        )

    def epistemic_along(self, obs: torch.Tensor, actions: torch.Tensor, predicted: torch.Tensor) -> torch.Tensor | None:
        """Epistemic variance `(S × H × obs_dim)` of each step of the chosen sequence, from the state the plan
        believed in (s_0 the observation, then the predicted ones) under its action; None for a model without one.
        One predict call of S × H rows."""
        states = torch.cat([obs[:, None, :], predicted[:, :-1]], dim=1)
        return epistemic_variance(self.model, torch.cat([states, actions], dim=-1))


BUILT_IN = {
    "random_shooting": "mbrl_mujoco.planning.random_shooting:RandomShooting",
    "cem": "mbrl_mujoco.planning.cem:CEM",
}
"""The planners of this package, by name: random shooting (the paper's) first."""


def planner_names() -> tuple[str, ...]:
    """Every registered planner: the built-in ones, then the installed plugins (read now, not at import)."""
    return plugins.names(BUILT_IN, ENTRY_POINTS)


def planner_class(name: str) -> type[Planner]:
    """The planner class registered as `name`, or `module:Class` itself; ValueError naming the valid ones."""
    return plugins.load(name, built_in=BUILT_IN, group=ENTRY_POINTS, base=Planner, what="planner")
