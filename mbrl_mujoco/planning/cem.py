"""The cross-entropy method as PETS ran it (Chua et al. 2018, "Deep Reinforcement Learning in a Handful of Trials
using Probabilistic Dynamics Models", Appendix and its reference optimiser): a Gaussian over action sequences,
refitted to its elites a few times per step, smoothed with momentum α, sampled within the action box.

Per step and seed: the mean starts from the last step's solution shifted by one step (the box's middle appended;
the box's middle at an episode's start; always the middle with `cem_warm_start=false`), the variance from
(high − low)² / 16. Each of `cem_iterations`
iterations draws a population from N(mean, σ²) truncated at ±2σ, σ² = min(var, (distance to the nearer bound / 2)²)
so that no draw leaves the box; the `cem_elite_fraction` best sequences give the new mean and (population)
variance, mixed as α·old + (1 − α)·new. The plan is the final mean, as PETS executes it (`cem_plan=best`: the best
sequence any iteration drew, as mbrl-lib's optimiser returns by default).

Found on the pendulum swing-up: a mean at the box's edge has no variance there (the bound above), and the warm
start carries it to the next step, so a plan that saturates the torque can stay saturated, spinning the pendulum.
`cem_warm_start=false` is the check (docs/planners.md).

Defaults are PETS's (5 iterations, 10 % elites: 50 of its 500, α = 0.1). Its population is 500 per iteration;
here the N sequences of a step are shared by the iterations (population N / iterations), so that CEM and random
shooting cost the same model calls per step (one more sequence per seed for CEM: the final mean, imagined to show
its plan). PETS stops early once every variance is below 0.001; with 5 iterations that rarely happens, and seeds
in lockstep keep one iteration count, so every iteration runs.
"""

from __future__ import annotations

import torch

from mbrl_mujoco.config import PlannerConfig
from mbrl_mujoco.events import Plan
from mbrl_mujoco.models.mlp import truncated_normal
from mbrl_mujoco.planning.base import Planner, best, score


class CEM(Planner):
    settings = ("cem_iterations", "cem_elite_fraction", "cem_alpha", "cem_plan", "cem_warm_start")

    @classmethod
    def check_config(cls, config: PlannerConfig) -> None:
        if not 1 <= config.cem_iterations <= config.n_sequences:
            raise ValueError(f"planner.cem_iterations must lie in [1, n_sequences = {config.n_sequences}], got "
                             f"{config.cem_iterations}")
        population = config.n_sequences // config.cem_iterations
        if not 0 < config.cem_elite_fraction <= 1:
            raise ValueError(f"planner.cem_elite_fraction must lie in (0, 1], got {config.cem_elite_fraction}")
        if not 0 <= config.cem_alpha < 1:
            raise ValueError(f"planner.cem_alpha must lie in [0, 1), got {config.cem_alpha}")
        if config.n_runners_up >= population:
            raise ValueError(f"planner.n_runners_up must be below CEM's population n_sequences / cem_iterations = "
                             f"{population}, got {config.n_runners_up}")

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.check_config(self.config)
        self.population = self.config.n_sequences // self.config.cem_iterations
        self.elites = max(1, round(self.config.cem_elite_fraction * self.population))
        self.reset()

    def reset(self) -> None:
        self.last: torch.Tensor | None = None
        """The last step's solution `(S × H × act_dim)`, None at an episode's start."""

    @classmethod
    def rounds(cls, config: PlannerConfig) -> int:
        return config.cem_iterations

    @property
    def model_calls(self) -> int:
        return self.population * self.config.cem_iterations + 1

    def initial(self, n_seeds: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The sampling distribution's mean and variance `(S × H × act_dim)` before this step's first iteration."""
        shape = (n_seeds, self.config.horizon, self.task.act_dim)
        middle = ((self.low + self.high) / 2).expand(shape)
        warm = self.last is not None and self.config.cem_warm_start
        mean = torch.cat([self.last[:, 1:], middle[:, -1:]], dim=1) if warm else middle
        return mean, ((self.high - self.low) ** 2 / 16).expand(shape)

    def sample(self, mean: torch.Tensor, var: torch.Tensor) -> torch.Tensor:
        """A population `(S × P × H × act_dim)` from N(mean, σ²) truncated at ±2σ within the box, seed k's from its
        own planner stream."""
        bound = torch.minimum(mean - self.low, self.high - mean) / 2
        std = torch.minimum(var, bound.square()).sqrt()
        shape = (self.population, *mean.shape[1:])
        z = torch.stack([truncated_normal(shape, 1.0, g, dtype=mean.dtype) for g in self.generators])
        return (mean[:, None] + z * std[:, None]).clamp(self.low, self.high)  # the clamp only absorbs rounding

    def __call__(self, obs: torch.Tensor, *, uncertainty: bool = True) -> Plan:
        alpha = self.config.cem_alpha
        mean, var = self.initial(obs.shape[0])
        seen = []  # every iteration's best (cem_plan 'best'), for the candidates too
        for _ in range(self.config.cem_iterations):
            actions = self.sample(mean, var)
            predicted = self.model.imagine(obs, actions)
            scored = best(self.elites, actions, predicted, score(self.task, obs, actions, predicted))
            seen.append(scored)
            mean = alpha * mean + (1 - alpha) * scored[0].mean(dim=1)
            var = alpha * var + (1 - alpha) * scored[0].var(dim=1, correction=0)
        pooled = [torch.cat(parts, dim=1) for parts in zip(*seen)]
        k = self.config.n_runners_up
        if self.config.cem_plan == "mean":
            chosen = mean[:, None]
            predicted = self.model.imagine(obs, chosen)
            executed = (chosen, predicted, score(self.task, obs, chosen, predicted))
            plan = [torch.cat(pair, dim=1) for pair in zip(executed, best(k, *pooled))]
            self.last = mean
        else:
            plan = best(k + 1, *pooled)
            self.last = plan[0][:, 0]
        return self.plan_of(obs, *plan, uncertainty=uncertainty)
