"""Exploration (the paper's Algorithm 3 and its ε-greedy switch): information gain over random candidate actions.

Streams. Every step, every seed draws its coin and its candidates, whether it explores or not, so those streams
advance in lockstep. The model is queried only on steps where some seed explores (the GP's variance costs O(M²) per
candidate, so querying every step would cost it a third of the planning time), and the query's draws from the
model's streams (the dropout masks of MC dropout) are rolled back for the seeds that did not explore. So seed k's
streams never depend on the other seeds' coins, and seed k alone equals seed k beside others.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from mbrl_mujoco.config import PlannerConfig
from mbrl_mujoco.models.base import DynamicsModel
from mbrl_mujoco.seeding import uniform
from mbrl_mujoco.tasks import Task


def epsilon(episode: int, config: PlannerConfig) -> float:
    """Probability to explore: 1 in episode 0 (the random first episode), `config.epsilon` after."""
    return 1.0 if episode == 0 else config.epsilon


def epistemic_variance(model: DynamicsModel, inputs: torch.Tensor) -> torch.Tensor | None:
    """The model's epistemic variance `(S × B × out_dim)` at `inputs (S × B × in_dim)`, or None for a model without
    one, including one that predicts only from the physics state (the oracle, which knows it exactly)."""
    if model.predicts_from_state:
        return None
    return model.predict(inputs, variance=True).epistemic


def information_gain(model: DynamicsModel, obs: torch.Tensor, candidates: torch.Tensor) -> torch.Tensor:
    """Per seed, the candidate whose one-step prediction has the largest summed epistemic variance, `(S × act_dim)`,
    from `obs (S × obs_dim)` and `candidates (S × C × act_dim)`. A model without epistemic uncertainty (its
    Prediction.epistemic is None) gets the first candidate: a uniformly random action."""
    s, c = candidates.shape[:2]
    inputs = torch.cat([obs[:, None, :].expand(s, c, -1), candidates], dim=-1)
    epistemic = epistemic_variance(model, inputs)
    if epistemic is None:
        return candidates[:, 0]
    best = epistemic.sum(dim=-1).argmax(dim=1)
    return candidates[torch.arange(s, device=candidates.device), best]


class Explorer:
    """The exploration side of one cell: each seed's coin and candidate streams."""

    def __init__(
        self,
        task: Task,
        model: DynamicsModel,
        config: PlannerConfig,
        coins: Sequence[np.random.Generator],
        generators: Sequence[torch.Generator],
    ):
        if not len(coins) == len(generators) == model.n_seeds:
            raise ValueError(
                f"need one coin and one candidate generator per seed ({model.n_seeds}), "
                f"got {len(coins)} and {len(generators)}"
            )
        self.task, self.model, self.config = task, model, config
        self.coins, self.generators = list(coins), list(generators)
        self.low = torch.as_tensor(task.act_low, device=model.device, dtype=model.dtype)
        self.high = torch.as_tensor(task.act_high, device=model.device, dtype=model.dtype)

    def coin(self, episode: int) -> np.ndarray:
        """`(S,)` bool: which seeds explore this step (one draw from each seed's coin stream, every step)."""
        eps = epsilon(episode, self.config)
        return np.array([rng.random() < eps for rng in self.coins])

    def candidates(self) -> torch.Tensor:
        """Candidate actions `(S × C × act_dim)`, uniform in the action box, seed k's from its own stream."""
        return uniform(self.generators, (self.config.n_explore_candidates, self.task.act_dim), self.low, self.high)

    def random_action(self) -> torch.Tensor:
        """A uniformly random action per seed `(S × act_dim)` (the random first episode), from the candidate stream."""
        return self.candidates()[:, 0]

    def __call__(self, obs: torch.Tensor, explore: np.ndarray) -> torch.Tensor | None:
        """The exploration action of every seed `(S × act_dim)` from `obs (S × obs_dim)`, or None when no seed
        explores (`explore (S,)` bool, this step's coins). Only the exploring seeds' model streams advance."""
        candidates = self.candidates()
        if not explore.any():
            return None
        idle = [g for g, on in zip(self.model.generators, explore) if not on]
        saved = [g.get_state() for g in idle]
        action = information_gain(self.model, obs, candidates)
        for g, state in zip(idle, saved):
            g.set_state(state)
        return action
