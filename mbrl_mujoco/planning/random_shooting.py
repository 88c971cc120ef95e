"""Random shooting (the paper's Algorithm 2), batched over seeds × sequences: sample, imagine, score, argmax."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from mbrl_mujoco.config import PlannerConfig
from mbrl_mujoco.events import Plan
from mbrl_mujoco.models.base import DynamicsModel
from mbrl_mujoco.planning.exploration import epistemic_variance
from mbrl_mujoco.seeding import uniform
from mbrl_mujoco.tasks import Task


def score(task: Task, obs: torch.Tensor, actions: torch.Tensor, predicted: torch.Tensor) -> torch.Tensor:
    """J = Σ_{t<H} r(s_t, a_t) per sequence, `(S × N)`, for `obs (S × obs_dim)`, `actions (S × N × H × act_dim)` and
    `predicted (S × N × H × obs_dim)` (entry t the state after action t): s_0 is the current observation, s_t for
    t ≥ 1 the predicted one; the state after the last action has no action to be scored with."""
    s, n = actions.shape[:2]
    first = obs[:, None, None, :].expand(s, n, 1, obs.shape[-1])
    states = torch.cat([first, predicted[:, :, :-1]], dim=2)
    return task.reward(states, actions).sum(dim=-1)


def _host(x: torch.Tensor) -> np.ndarray:
    return x.detach().to("cpu", torch.float64).numpy()


class RandomShooting:
    """The planner of one cell: N sequences of H actions per seed, drawn uniformly from the action box by each
    seed's planner stream, rolled through the model's mean and scored with the task's reward.

    Built once per run so that the step path only samples, predicts and reduces.
    """

    def __init__(
        self,
        task: Task,
        model: DynamicsModel,
        config: PlannerConfig,
        generators: Sequence[torch.Generator],
    ):
        if len(generators) != model.n_seeds:
            raise ValueError(f"need one planner generator per seed ({model.n_seeds}), got {len(generators)}")
        self.task, self.model, self.config = task, model, config
        self.generators = list(generators)
        self.low = torch.as_tensor(task.act_low, device=model.device, dtype=model.dtype)
        self.high = torch.as_tensor(task.act_high, device=model.device, dtype=model.dtype)

    def sample(self) -> torch.Tensor:
        """Action sequences `(S × N × H × act_dim)`, seed k's from its own planner stream."""
        shape = (self.config.n_sequences, self.config.horizon, self.task.act_dim)
        return uniform(self.generators, shape, self.low, self.high)

    def __call__(self, obs: torch.Tensor, *, physics: np.ndarray | None = None, uncertainty: bool = True) -> Plan:
        """Plan from `obs (S × obs_dim)` (model device and dtype); `physics (S × nstate)` is the simulator's true
        state, which only the oracle reads. `uncertainty=False` skips the epistemic variance along the chosen
        sequence (Plan.epistemic is then None), for callers that do not look at it."""
        actions = self.sample()
        predicted = self.model.imagine(obs, actions, physics=physics)
        returns = score(self.task, obs, actions, predicted)
        top_returns, top = returns.topk(self.config.n_runners_up + 1, dim=1)  # sorted, best first
        top_actions = torch.take_along_dim(actions, top[:, :, None, None], dim=1)
        top_predicted = torch.take_along_dim(predicted, top[:, :, None, None], dim=1)
        epistemic = self.epistemic_along(obs, top_actions[:, 0], top_predicted[:, 0]) if uncertainty else None
        return Plan(
            actions=_host(top_actions[:, 0]),
            predicted=_host(top_predicted[:, 0]),
            epistemic=None if epistemic is None else _host(epistemic),
            planned_return=_host(top_returns[:, 0]),
            runner_actions=_host(top_actions[:, 1:]),
            runner_predicted=_host(top_predicted[:, 1:]),
            runner_returns=_host(top_returns[:, 1:]),
        )

    def epistemic_along(self, obs: torch.Tensor, actions: torch.Tensor, predicted: torch.Tensor) -> torch.Tensor | None:
        """Epistemic variance `(S × H × obs_dim)` of each step of the chosen sequence, from the state the plan
        believed in (s_0 the observation, then the predicted ones) under its action; None for a model without one.
        One predict call of S × H rows."""
        states = torch.cat([obs[:, None, :], predicted[:, :-1]], dim=1)
        return epistemic_variance(self.model, torch.cat([states, actions], dim=-1))
