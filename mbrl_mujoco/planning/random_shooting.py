"""Random shooting (the paper's Algorithm 2), batched over seeds × sequences: sample, imagine, score, argmax."""

from __future__ import annotations

import torch

from mbrl_mujoco.events import Plan
from mbrl_mujoco.planning.base import Planner, best, score
from mbrl_mujoco.seeding import uniform


class RandomShooting(Planner):
    """N sequences of H actions per seed, drawn uniformly from the action box by each seed's planner stream, rolled
    through the model's mean and scored with the task's reward; the best one is the plan."""

    def sample(self) -> torch.Tensor:
        """Action sequences `(S × N × H × act_dim)`, seed k's from its own planner stream."""
        shape = (self.config.n_sequences, self.config.horizon, self.task.act_dim)
        return uniform(self.generators, shape, self.low, self.high)

    def __call__(self, obs: torch.Tensor, *, uncertainty: bool = True) -> Plan:
        actions = self.sample()
        predicted = self.model.imagine(obs, actions)
        top = best(self.config.n_runners_up + 1, actions, predicted, score(self.task, obs, actions, predicted))
        return self.plan_of(obs, *top, uncertainty=uncertainty)
