"""The oracle: the task's own simulator used as the dynamics model, rolled out from the true physics state.

It is the upper bound of random shooting on a task (MBBL reports the same row as GT-RS): the planner sees exactly
what will happen. It learns nothing and predicts only through `imagine()`, from the physics state the loop tells
it before each plan (`observe_state`).
"""

from __future__ import annotations


import numpy as np
import torch

from mbrl_mujoco.models.base import DynamicsModel, FitReport, Prediction
from mbrl_mujoco.sim import make_sim
from mbrl_mujoco.tasks import Task


class Oracle(DynamicsModel):
    """The task's own simulator as the model, rolled out for all S × N planned sequences at once.

    Epistemic and aleatoric uncertainty: none (the simulator is deterministic and known), so exploration falls back
    to the uniformly random action, as for the deterministic NN.

    `predict()` is not available: an (observation, action) pair does not determine the next observation in general
    (the inverted double pendulum's constraint force and the reacher's lagging fingertip reading depend on more
    than the observation shows, and x positions are left out of the locomotion tasks' observations), so the oracle
    would have to guess the hidden state. Rather than guess, it predicts only from the physics state.
    """

    predicts_from_state = True
    state_attributes = ("state",)

    def state_dict(self) -> dict:
        state = super().state_dict()
        state["state"] = None if self.state is None else torch.from_numpy(self.state)  # a tensor: no numpy pickled
        return state

    def load_state_dict(self, state: dict) -> None:
        saved = state.get("state")
        if saved is not None and (not isinstance(saved, torch.Tensor) or saved.dtype != torch.float64
                                  or saved.dim() != 2 or saved.shape[0] != self.n_seeds):
            raise ValueError(f"Oracle.state should be a float64 tensor with a row per seed ({self.n_seeds})")
        super().load_state_dict({**state, "state": None})
        self.state = None if saved is None else saved.numpy().copy()

    def __init__(self, *, task: Task, backend: str = "mujoco", **kwargs):
        """`kwargs` as DynamicsModel's; `task` and `backend` name the simulator it rolls out."""
        super().__init__(**kwargs)
        self.task = task
        self.backend = backend
        self.sim = make_sim(task, 1, backend)  # its rollout() leaves its one copy untouched; only rollout is used
        self.state: np.ndarray | None = None
        """The true state `(S × nstate)` the next imagined rollouts start from (`observe_state`)."""

    @classmethod
    def for_task(cls, task: Task, *, backend: str = "mujoco", **kwargs) -> Oracle:
        return cls(in_dim=task.obs_dim + task.act_dim, out_dim=task.obs_dim, task=task, backend=backend, **kwargs)

    def fit(self, inputs: torch.Tensor, targets: torch.Tensor) -> FitReport:
        """Learns nothing. Checks its inputs as every model does, so that bad data fails the same way everywhere."""
        self.check_fit_data(inputs, targets)
        zeros = np.zeros(self.n_seeds)
        return FitReport(epochs=np.zeros(self.n_seeds, dtype=np.int64), train_loss=zeros, val_loss=zeros.copy())

    def predict(self, inputs: torch.Tensor, *, variance: bool = True) -> Prediction:
        raise NotImplementedError(
            "the oracle cannot predict from (observation, action) alone, since the observation does not determine "
            "the physics state; it predicts only through observe_state(sim.get_state()), then imagine(obs, actions)"
        )

    def observe_state(self, physics: np.ndarray) -> None:
        physics = np.asarray(physics, dtype=np.float64)
        if physics.ndim != 2 or physics.shape[0] != self.n_seeds:
            raise ValueError(f"physics must have one row per seed ({self.n_seeds}), got shape {physics.shape}")
        self.state = physics.copy()

    def imagine(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Observations `(S × N × H × obs_dim)` along `actions (S × N × H × act_dim)` from the true states last
        observed (`observe_state`, the simulator's `get_state()`); `obs (S × obs_dim)` is not needed. Actions are
        clipped to the box, as the simulator clips them."""
        if self.state is None:
            raise ValueError("the oracle needs the simulator's true state first: observe_state(sim.get_state())")
        if actions.ndim != 4:
            raise ValueError(f"actions must have shape (S, N, H, {self.task.act_dim}), got {tuple(actions.shape)}")
        n_seeds, n_seq, horizon = actions.shape[:3]
        physics = self.state
        if n_seeds != self.n_seeds:
            raise ValueError(f"actions must have one row per seed ({self.n_seeds}), got shape {tuple(actions.shape)}")
        flat_actions = actions.detach().to("cpu", torch.float64).numpy().reshape(n_seeds * n_seq, horizon, -1)
        flat_states = np.repeat(physics, n_seq, axis=0)  # sequence k of seed s starts from seed s's state
        predicted = self.sim.rollout(flat_states, flat_actions)
        predicted = predicted.reshape(n_seeds, n_seq, horizon, self.task.obs_dim)
        return torch.as_tensor(predicted, dtype=self.dtype, device=self.device)
