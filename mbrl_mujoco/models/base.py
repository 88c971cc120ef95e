"""The dynamics-model protocol: fit on (observation + action → observation change), predict with uncertainty."""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import ClassVar, NamedTuple, Sequence

import numpy as np
import torch

from mbrl_mujoco.config import ModelConfig
from mbrl_mujoco.tasks import Task


class Prediction(NamedTuple):
    """What every model returns, each `(S × B × out_dim)` on the model's device; None where it has no such term."""

    mean: torch.Tensor
    epistemic: torch.Tensor | None
    aleatoric: torch.Tensor | None


@dataclass(frozen=True)
class FitReport:
    """What one fit did, per seed (and per ensemble member where there are members): numpy arrays `(S,)` or `(S × E)`,
    row k for seed k.

    The loop stores each seed's value after every episode's fit (the mean over members) as the diagnostics
    `train_epochs`, `train_loss` and `val_loss`; they describe the fit, they do not rank models (each model's loss
    is its own objective, in its own units). None may be infinite; NaN means "not measured".
    """

    epochs: np.ndarray
    """Passes over the training rows (the NNs, early stopping included), optimiser steps (the fitted GP), 1 for a
    closed-form fit, 0 for a model that learns nothing (the oracle)."""
    train_loss: np.ndarray
    """The model's training objective on its training rows at the weights it keeps: MSE per element of the observation
    change (deterministic NNs, plus their regulariser where they have one), Gaussian NLL per element (probabilistic
    ensemble, concrete dropout), negative log marginal likelihood per point (GP)."""
    val_loss: np.ndarray
    """The same objective on the held-out validation rows; NaN for a model that holds no rows out (the GP, a
    closed-form fit on the whole buffer)."""


class ModelDiverged(RuntimeError):
    """A fit produced a non-finite loss or non-finite parameters; the model must not be used for planning."""


def check_finite(name: str, array: torch.Tensor | np.ndarray) -> None:
    """Raise ValueError naming `name` if `array` holds NaN or infinite values."""
    if isinstance(array, torch.Tensor):
        # A finite sum has finite terms (a NaN or an infinity survives a sum), and one reduction is cheap where
        # it runs at every plan; only a sum that overflows needs the element-wise look.
        finite = math.isfinite(array.sum()) or bool(torch.isfinite(array).all())
    else:
        finite = np.isfinite(array).all()
    if not finite:
        raise ValueError(f"{name} contains NaN or infinite values; it must be finite")


def check_fits(saved, template, what: str) -> None:
    """Raise ValueError naming the entry where `saved` (a checkpoint's state) differs in structure from `template`
    (the same component's own state, freshly built): a tensor of another shape or dtype, a list of another length,
    a dictionary of other keys, a value of another type. A None in `template` (not learnt yet) admits anything,
    which the component's own loading checks."""
    if template is None:
        return
    if isinstance(template, torch.Tensor):
        if not isinstance(saved, torch.Tensor) or saved.shape != template.shape or saved.dtype != template.dtype:
            got = (f"{tuple(saved.shape)} {saved.dtype}" if isinstance(saved, torch.Tensor) else type(saved).__name__)
            raise ValueError(f"{what} should be a {tuple(template.shape)} {template.dtype} tensor, got {got}")
    elif isinstance(template, (list, tuple)):
        if not isinstance(saved, (list, tuple)) or len(saved) != len(template):
            raise ValueError(f"{what} should be a sequence of {len(template)}, got {_described(saved)}")
        for i, (s, t) in enumerate(zip(saved, template)):
            check_fits(s, t, f"{what}[{i}]")
    elif isinstance(template, dict):
        if not isinstance(saved, dict) or set(saved) != set(template):
            raise ValueError(f"{what} should have the entries {sorted(template)}, got {_described(saved)}")
        for key in template:
            check_fits(saved[key], template[key], f"{what}.{key}")
    elif type(saved) is not type(template):
        raise ValueError(f"{what} should be a {type(template).__name__}, got {type(saved).__name__}")


def on_device(value, device: torch.device):
    """`value` with its tensors on `device` (a checkpoint is read onto the CPU), each still a leaf tensor with its
    own requires_grad, as an optimiser needs; a tensor already there is kept as it is."""
    if isinstance(value, torch.Tensor):
        if value.device == torch.device(device):
            return value
        return value.detach().to(device).requires_grad_(value.requires_grad)
    if isinstance(value, (list, tuple)):
        return type(value)(on_device(v, device) for v in value)
    if isinstance(value, dict):
        return {k: on_device(v, device) for k, v in value.items()}
    return value


def _described(value) -> str:
    if isinstance(value, dict):
        return f"the entries {sorted(map(str, value))}"
    if isinstance(value, (list, tuple)):
        return f"a sequence of {len(value)}"
    return f"a {type(value).__name__}"


class DynamicsModel(abc.ABC):
    """S independent models (one per seed) trained and queried in one batched call.

    `settings` names the `ModelConfig` fields the class reads; `--set model.<field>` of any other is refused, since
    it would make a variant (a table row of its own) that behaves exactly as the profile's own configuration.

    Inputs are `[observation, action]` `(S × N × in_dim)`, targets the observation change `(S × N × out_dim)`.
    `generators[k]` is seed k's private random stream (initialisation, minibatch order, dropout masks).

    The contract a model of one's own keeps (`mbrl_mujoco.testing.check_model` checks each point):

    - `fit(inputs, targets)` returns a `FitReport` (see there), and a second fit on more rows continues from the
      first. It raises `ValueError`, before changing the model, for: no rows (N = 0); inputs not
      `(S × N × in_dim)` or targets not `(S × N × out_dim)` (another width, another seed count); inputs and targets
      of different row counts; NaN or infinite values. `self.check_fit_data(inputs, targets)` raises exactly these,
      with messages naming the argument, the shape or value it got and the shape it needs ("inputs must have shape
      (S=3 × N × 4), got (3, 48, 3)"); call it first. A model needing more rows passes `min_rows`.
    - `predict(inputs)` returns a `Prediction` whose mean is `(S × B × out_dim)` in the model's dtype and device,
      with `epistemic`/`aleatoric` None or the same shape, finite and ≥ 0. It raises `ValueError` for queries not
      `(S × B × in_dim)` or not finite: `self.check_queries(inputs)`.
    - Seed k's predictions depend only on seed k's data and generator, not on the seeds beside it.
    - A bad input is a `ValueError`, never another exception: the command line prints its message as one line.
    """

    settings: ClassVar[tuple[str, ...]] = ()
    label: ClassVar[str] = "DynamicsModel"
    """The model's name in tables and plots; a class that sets none is labelled by its class name."""
    state_attributes: ClassVar[tuple[str, ...] | None] = None
    """The attributes that change as the model learns, each a tensor, a number, None, or a list or tuple of them:
    what `state_dict` saves for a cell's checkpoint, beside the seeds' generators. None (a plugin model that says
    nothing): the model cannot express its state so, and its runs keep no checkpoints."""
    predicts_from_state: ClassVar[bool] = False
    """True for a model that predicts only from the simulator's true state (the oracle): it has no `predict`, is
    told the state before each plan (`observe_state`), and is measured through `imagine`."""

    @classmethod
    def profile_defaults(cls, profile: str, env: str) -> dict:
        """A model of one's own (a plugin): its `ModelConfig` fields under `profile` ('paper' or 'quick') on task `env`,
        beyond ModelConfig's defaults, e.g. `{"hidden": (200, 200)}`; only fields it reads (`settings`). No fields by
        default. The built-in models are sized by the profiles themselves (`profiles.paper_profile`)."""
        return {}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "label" not in vars(cls):
            cls.label = cls.__name__

    def __init__(
        self,
        *,
        in_dim: int,
        out_dim: int,
        config: ModelConfig,
        generators: Sequence[torch.Generator],
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
        capacity: int | None = None,
    ):
        """`capacity` is the replay buffer's capacity, the N of the Bayesian regularisers under
        `config.regularizer_n = 'capacity'` (None: unknown, which that setting refuses)."""
        self.in_dim, self.out_dim = in_dim, out_dim
        self.capacity = capacity
        self.config = config
        self.generators = list(generators)
        self.n_seeds = len(self.generators)
        self.device = torch.device(device)
        self.dtype = dtype

    def check_fit_data(self, inputs: torch.Tensor, targets: torch.Tensor, *, min_rows: int = 1) -> None:
        """Raise ValueError unless `inputs (S × N × in_dim)` and `targets (S × N × out_dim)` are finite, agree,
        and hold at least `min_rows` rows (the NNs need 2: one to train on, one to validate on)."""
        for name, array, dim in (("inputs", inputs, self.in_dim), ("targets", targets, self.out_dim)):
            if array.dim() != 3 or array.shape[0] != self.n_seeds or array.shape[2] != dim:
                raise ValueError(f"{name} must have shape (S={self.n_seeds} × N × {dim}), got {tuple(array.shape)}")
        rows = inputs.shape[1]
        if rows != targets.shape[1]:
            raise ValueError(f"inputs and targets must have the same number of rows, got {rows} and {targets.shape[1]}")
        if rows == 0:
            raise ValueError("cannot fit on an empty buffer: inputs and targets have 0 rows; collect transitions first")
        if rows < min_rows:
            raise ValueError(f"fitting {type(self).__name__} needs at least {min_rows} transitions, got {rows}")
        check_finite("inputs", inputs)
        check_finite("targets", targets)

    def check_queries(self, inputs: torch.Tensor) -> None:
        """Raise ValueError unless the queries `inputs (S × B × in_dim)` have that shape and are finite."""
        if inputs.dim() != 3 or inputs.shape[0] != self.n_seeds or inputs.shape[2] != self.in_dim:
            raise ValueError(f"queries must have shape (S={self.n_seeds} × B × {self.in_dim}), got {tuple(inputs.shape)}")
        check_finite("queries", inputs)

    def check_rollout(self, obs: torch.Tensor, actions: torch.Tensor) -> None:
        """Raise ValueError unless `imagine`'s `obs (S × obs_dim)` and `actions (S × N × H × act_dim)` have those
        shapes and are finite (for an `imagine` that checks once rather than at every step)."""
        act_dim = self.in_dim - self.out_dim
        if obs.shape != (self.n_seeds, self.out_dim) or actions.dim() != 4 or (
                actions.shape[0], actions.shape[3]) != (self.n_seeds, act_dim):
            raise ValueError(f"imagine needs obs (S={self.n_seeds} × {self.out_dim}) and actions (S × N × H × {act_dim}), "
                             f"got shapes {tuple(obs.shape)} and {tuple(actions.shape)}")
        check_finite("obs", obs)
        check_finite("actions", actions)

    def state_dict(self) -> dict:
        """What a checkpoint holds of the model: its generators' states and its `state_attributes`, only tensors and
        plain values (loaded with `torch.load(weights_only=True)`, which executes nothing). NotImplementedError for
        a model that does not declare its state."""
        if self.state_attributes is None:
            raise NotImplementedError(f"{type(self).__name__} does not declare its state (state_attributes)")
        return {"generators": [g.get_state() for g in self.generators],
                **{name: getattr(self, name, None) for name in self.state_attributes}}  # None: not set yet

    def load_state_dict(self, state: dict) -> None:
        """Restore what `state_dict` gave, on a model built from the same configuration; ValueError naming the entry
        when `state` does not fit this model (another shape, type or length than its own)."""
        check_fits(state, self.state_dict(), type(self).__name__)
        for generator, saved in zip(self.generators, state["generators"]):
            generator.set_state(saved)
        for name in self.state_attributes or ():
            setattr(self, name, on_device(state[name], self.device))

    @classmethod
    def for_task(cls, task: Task, **kwargs) -> DynamicsModel:
        """A model of `task`'s dynamics: inputs observation + action, outputs the observation change."""
        return cls(in_dim=task.obs_dim + task.act_dim, out_dim=task.obs_dim, **kwargs)

    def observe_state(self, physics: np.ndarray) -> None:
        """The simulator's true state `(S × nstate)` now, before a plan from it; only a model that
        `predicts_from_state` reads it, learnt models never see it."""

    @abc.abstractmethod
    def fit(self, inputs: torch.Tensor, targets: torch.Tensor) -> FitReport:
        """Train every seed's model on its own data, warm-starting from the previous fit."""

    @abc.abstractmethod
    def predict(self, inputs: torch.Tensor, *, variance: bool = True) -> Prediction:
        """Predicted observation change for `inputs (S × B × in_dim)`; `variance=False` may skip the variances."""

    def imagine(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Predicted observations `(S × N × H × obs_dim)` along `actions (S × N × H × act_dim)` from `obs (S × obs_dim)`,
        propagating the predictive mean; entry t is the observation after the t-th action."""
        n, horizon = actions.shape[1], actions.shape[2]
        state = obs[:, None, :].expand(-1, n, -1)
        predicted = []
        for t in range(horizon):
            state = state + self.predict(torch.cat([state, actions[:, :, t]], dim=-1), variance=False).mean
            predicted.append(state)
        return torch.stack(predicted, dim=2)
