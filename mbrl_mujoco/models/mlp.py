"""The batched MLP, and the three models built on it: deterministic NN, deterministic ensemble, anchored ensemble.

One set of stacked parameters serves all S seeds × E members: layer l's weights are one tensor `(S·E × in × out)`
(seed-major: row `s·E + e` is seed s's member e) and the forward pass is one `baddbmm` per layer over that axis.
`NeuralModel` holds what the NN-based models share (input checks, optional standardisation, the training loop);
ConcreteDropoutNN (concrete_dropout.py) builds on it too.

Initialisation: Glorot (Xavier) uniform weights and zero biases, each member drawn from its seed's generator.
That is Keras' Dense default, which the authors' code used, rather than torch's Linear default. The anchored
ensemble instead starts at its anchors, drawn from its prior (Pearce et al. 2020).
"""

from __future__ import annotations

import abc
import math
from typing import Sequence

import torch

from mbrl_mujoco.models.base import DynamicsModel, FitReport, Prediction
from mbrl_mujoco.models.standardize import Standardizer
from mbrl_mujoco.models.training import train


def layer_sizes(in_dim: int, hidden: Sequence[int], out_dim: int) -> list[tuple[int, int]]:
    """`(fan_in, fan_out)` of every dense layer of an MLP `in_dim → hidden… → out_dim`."""
    dims = [in_dim, *hidden, out_dim]
    return list(zip(dims[:-1], dims[1:]))


def glorot_uniform(
    sizes: Sequence[tuple[int, int]], generators: Sequence[torch.Generator], members: int, *, device, dtype
) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """Weights `(S·E × fan_in × fan_out)` ~ U(±√(6 / (fan_in + fan_out))) and zero biases `(S·E × 1 × fan_out)`.

    Seed s draws all its members' weights, layer by layer, from `generators[s]` alone, so its initialisation does
    not depend on the other seeds."""
    weights = []
    for fan_in, fan_out in sizes:
        limit = math.sqrt(6.0 / (fan_in + fan_out))
        draws = [torch.rand(members, fan_in, fan_out, generator=g, device=g.device, dtype=dtype) for g in generators]
        weights.append(((torch.cat(draws).to(device) * 2 - 1) * limit).requires_grad_())
    biases = [torch.zeros(len(generators) * members, 1, n, device=device, dtype=dtype, requires_grad=True) for _, n in sizes]
    return weights, biases


def mlp_forward(weights: Sequence[torch.Tensor], biases: Sequence[torch.Tensor], x: torch.Tensor) -> torch.Tensor:
    """`(P × B × out)` output of P stacked ReLU MLPs for `x (P × B × in)`; no activation after the last layer."""
    last = len(weights) - 1
    for i, (w, b) in enumerate(zip(weights, biases)):
        x = torch.baddbmm(b, x, w)
        if i < last:
            # In place when no graph is recorded (prediction): saves one pass over the activations.
            x = x.relu_() if not torch.is_grad_enabled() else torch.relu(x)
    return x


def device_generators(generators: Sequence[torch.Generator], device: torch.device) -> list[torch.Generator]:
    """One generator per seed on `device`: the given one where it already lives there, else a new one seeded by
    a draw from it (random numbers are drawn where the tensors live, so a GPU model needs GPU generators)."""
    out = []
    for g in generators:
        if g.device.type == device.type:
            out.append(g)
        else:
            seed = int(torch.randint(2**62, (1,), generator=g, device=g.device))
            out.append(torch.Generator(device=device).manual_seed(seed))
    return out


class NeuralModel(DynamicsModel):
    """What the NN-based models share: checks, optional standardisation, and fitting with `training.train`.

    A subclass sets `self.members` (E) and implements `parameters`, `objective` and `predict_standardized`.
    """

    members: int = 1

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        if not self.config.hidden or any(w < 1 for w in self.config.hidden):
            raise ValueError(f"{type(self).__name__} needs hidden layer widths ≥ 1 in config.hidden, got {self.config.hidden}")
        self.generators = device_generators(self.generators, self.device)
        self.scalers: tuple[Standardizer, Standardizer] | None = None
        """(inputs, targets) standardisers, fitted on the last fit's data when config.standardize is on."""
        self.n_data = 0
        """Rows of the last fit (the buffer size N that scales the Bayesian regularisers)."""

    @abc.abstractmethod
    def parameters(self) -> list[torch.Tensor]:
        """The trainable tensors, each with a leading axis of S·E members."""

    @abc.abstractmethod
    def objective(self, x: torch.Tensor, y: torch.Tensor, live: torch.Tensor) -> torch.Tensor:
        """Loss per member `(S·E,)` on `x (S × b × in)`, `y (S × b × out)`, both standardised (see training.Objective)."""

    @abc.abstractmethod
    def predict_standardized(self, x: torch.Tensor, *, variance: bool) -> Prediction:
        """The prediction for standardised `x (S × B × in)`, in standardised target units."""

    def fit(self, inputs: torch.Tensor, targets: torch.Tensor) -> FitReport:
        """Train every seed's model on its `inputs (S × N × in)`, `targets (S × N × out)`, warm-starting from the
        last fit. Report arrays are `(S,)` for a single network, `(S × E)` for an ensemble."""
        self.check_fit_data(inputs, targets, min_rows=2)  # one row to train on, one to validate on
        inputs = inputs.to(device=self.device, dtype=self.dtype)
        targets = targets.to(device=self.device, dtype=self.dtype)
        if self.config.standardize:
            self.scalers = (Standardizer.fit(inputs), Standardizer.fit(targets))
            inputs, targets = self.scalers[0].encode(inputs), self.scalers[1].encode(targets)
        self.n_data = inputs.shape[1]
        report = train(
            self.parameters(), self.objective, inputs, targets,
            members=self.members, generators=self.generators, config=self.config.train,
        )
        if self.members == 1:
            report = FitReport(report.epochs[:, 0], report.train_loss[:, 0], report.val_loss[:, 0])
        return report

    def predict(self, inputs: torch.Tensor, *, variance: bool = True) -> Prediction:
        """Predicted observation change for `inputs (S × B × in)`: mean, epistemic and aleatoric `(S × B × out)`
        or None; with `variance=False` only the mean is computed (the planner's path)."""
        self.check_queries(inputs)
        x = inputs.to(device=self.device, dtype=self.dtype)
        with torch.no_grad():
            if self.scalers is None:
                return self.predict_standardized(x, variance=variance)
            x_scaler, y_scaler = self.scalers
            mean, epistemic, aleatoric = self.predict_standardized(x_scaler.encode(x), variance=variance)
            return Prediction(
                y_scaler.decode(mean), y_scaler.decode_variance(epistemic), y_scaler.decode_variance(aleatoric)
            )


class _StackedMLP(NeuralModel):
    """S·E plain MLPs trained on the MSE; the prediction is the member mean, the epistemic variance the
    population variance (over E, not E − 1) of the member means."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.sizes = layer_sizes(self.in_dim, self.config.hidden, self.out_dim)
        self.weights, self.biases = self.initial_parameters()

    def initial_parameters(self) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        return glorot_uniform(self.sizes, self.generators, self.members, device=self.device, dtype=self.dtype)

    def parameters(self) -> list[torch.Tensor]:
        return [*self.weights, *self.biases]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Every member's output `(S·E × B × out)` for `x (S × B × in)` (each seed's rows go to all its members)."""
        s, b, d = x.shape
        if self.members > 1:
            x = x.unsqueeze(1).expand(s, self.members, b, d).reshape(s * self.members, b, d)
        return mlp_forward(self.weights, self.biases, x)

    def objective(self, x: torch.Tensor, y: torch.Tensor, live: torch.Tensor) -> torch.Tensor:
        return self.mse(x, y)

    def mse(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """The paper's MSE per member `(S·E,)`: squared error summed over output dimensions, averaged over rows."""
        out = self.forward(x).view(self.n_seeds, self.members, *y.shape[1:])
        return (out - y.unsqueeze(1)).square().sum(dim=-1).mean(dim=-1).flatten()

    def predict_standardized(self, x: torch.Tensor, *, variance: bool) -> Prediction:
        out = self.forward(x).view(self.n_seeds, self.members, x.shape[1], self.out_dim)
        if self.members == 1:
            return Prediction(out[:, 0], None, None)
        return Prediction(out.mean(dim=1), out.var(dim=1, correction=0) if variance else None, None)

    def member_predictions(self, inputs: torch.Tensor) -> torch.Tensor:
        """Each member's own prediction `(S × E × B × out)` in the data's units (diagnostics and tests)."""
        x = inputs.to(device=self.device, dtype=self.dtype)
        with torch.no_grad():
            if self.scalers is not None:
                x = self.scalers[0].encode(x)
            out = self.forward(x).view(self.n_seeds, self.members, x.shape[1], self.out_dim)
            if self.scalers is not None:
                out = out * self.scalers[1].std.unsqueeze(1) + self.scalers[1].mean.unsqueeze(1)
            return out


class DeterministicNN(_StackedMLP):
    """One MLP per seed trained on the MSE (the paper's Deterministic NN); no uncertainty."""

    members = 1


class _Ensemble(_StackedMLP):
    def __init__(self, **kwargs):
        config = kwargs["config"]
        if config.members < 2:
            raise ValueError(f"{type(self).__name__} needs config.members ≥ 2 (the paper uses 5), got {config.members}")
        self.members = config.members
        super().__init__(**kwargs)


class DeterministicEnsemble(_Ensemble):
    """E = config.members independently initialised MLPs per seed on the same data, no bootstrap (the paper's
    Deterministic Ensemble); the same minibatch order for all members of a seed, so initialisation alone
    makes them differ, as in the paper's §3."""


class AnchoredEnsemble(_Ensemble):
    """Anchored ensembling (Pearce et al. 2020): E MLPs, each pulled toward its own anchor drawn from the prior.

    Reading of DESIGN §2: the prior is N(0, σ²) per parameter with σ² = 20 / in_dim for the first layer's weights
    and biases and σ² = 1 / fan_in (the width of the layer below) for every later layer's weights and biases;
    each member starts at its anchor (Pearce et al.'s recipe); the loss per member is
    MSE + Σ_layers Γ_l ‖θ_l − θ_anc,l‖² / N with Γ_l = data_noise / σ²_l and N the rows of the fit (buffer size).
    """

    FIRST_LAYER_PRIOR_SCALE = 20.0

    def initial_parameters(self) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        self.prior_var = [
            self.FIRST_LAYER_PRIOR_SCALE / fan_in if i == 0 else 1.0 / fan_in for i, (fan_in, _) in enumerate(self.sizes)
        ]
        weights, biases = [], []
        for (fan_in, fan_out), var in zip(self.sizes, self.prior_var):
            std = math.sqrt(var)
            for shape, out in (((fan_in, fan_out), weights), ((1, fan_out), biases)):
                draws = [torch.randn(self.members, *shape, generator=g, device=g.device, dtype=self.dtype) for g in self.generators]
                out.append(torch.cat(draws).to(self.device) * std)
        self.anchors = [p.clone() for p in (*weights, *biases)]
        return [w.requires_grad_() for w in weights], [b.requires_grad_() for b in biases]

    def objective(self, x: torch.Tensor, y: torch.Tensor, live: torch.Tensor) -> torch.Tensor:
        gamma = [self.config.anchor_data_noise / var for var in self.prior_var] * 2  # weights, then biases
        penalty = sum(
            g * (p - anchor).square().flatten(1).sum(dim=1) for g, p, anchor in zip(gamma, self.parameters(), self.anchors)
        )
        return self.mse(x, y) + penalty / self.n_data

