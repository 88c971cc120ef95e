"""The batched MLP, and the three models built on it: deterministic NN, deterministic ensemble, anchored ensemble.

One set of stacked parameters serves all S seeds × E members: layer l's weights are one tensor `(S·E × in × out)`
(seed-major: row `s·E + e` is seed s's member e) and the forward pass is one `baddbmm` per layer over that axis.
`NeuralModel` holds what the NN-based models share (input checks, optional standardisation, the training loop);
ConcreteDropoutNN (concrete_dropout.py) builds on it too, and ProbabilisticEnsemble (prob_ensemble.py) on `_Ensemble`.

Choices (`ModelConfig` options; the first value named is the authors' Keras code, the default ours, kept bit for
bit so that stored results reproduce):

- `init` (deterministic NN and ensemble): 'glorot_uniform' (default) is Glorot (Xavier) uniform weights
  U(±√(6 / (fan_in + fan_out))) and zero biases in every layer: Keras' Dense default, rather than torch's Linear
  default. 'he_normal' is the authors' `kernel_initializer="he_normal"` on the hidden layers, Keras 2.3.1's
  VarianceScaling(scale=2, mode='fan_in', distribution='normal'): a normal with σ = √(2 / fan_in) / 0.8796…
  truncated at ±2σ (TF's truncated_normal; drawn here by redrawing the values beyond 2σ, not with
  torch.nn.init.trunc_normal_, whose algorithm differs between torch versions), with zero biases; their output
  layer `Dense(D)` set no initialiser, so it keeps Keras' Glorot uniform default under 'he_normal' too. Either
  way every member is drawn from its seed's generator alone, layer by layer. The anchored ensemble ignores
  `init`: its initial weights come from its prior (Pearce et al. 2020), see AnchoredEnsemble.
- `loss_reduction`: the squared error over output dimensions is 'sum'med (default) or averaged ('mean', Keras'
  `mean_squared_error`, the authors' det NN, ensemble and anchored data term); rows are averaged either way.
- `output_bias`: True (default) gives the output layer a bias; False (the authors' anchored ensemble,
  `Dense(D, use_bias=False)`) keeps it at zero, untrained, unregularised, and out of `parameters()`.
"""

from __future__ import annotations

import abc
import math
from typing import ClassVar, Mapping, Sequence

import torch

from mbrl_mujoco.config import ModelConfig
from mbrl_mujoco.models.base import DynamicsModel, FitReport, Prediction, check_fits, on_device
from mbrl_mujoco.models.standardize import Standardizer
from mbrl_mujoco.models.training import make_optimizer, train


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


HE_NORMAL_STD_CORRECTION = 0.87962566103423978
"""Keras 2.3.1's VarianceScaling divides σ by this, the std of a standard normal truncated at ±2, so that the
truncated draws keep the variance 2 / fan_in."""


def truncated_normal(shape: Sequence[int], std: float, generator: torch.Generator, *, dtype) -> torch.Tensor:
    """Draws of N(0, std²) truncated at ±2·std (TF's truncated_normal, as Keras' initialisers use): every value
    beyond 2σ is redrawn until none is left, all from `generator`, on its device."""
    x = torch.randn(*shape, generator=generator, device=generator.device, dtype=dtype)
    while True:
        outside = x.abs() > 2
        n = int(outside.sum())
        if n == 0:
            return x * std
        x[outside] = torch.randn(n, generator=generator, device=generator.device, dtype=dtype)


def he_normal(
    sizes: Sequence[tuple[int, int]], generators: Sequence[torch.Generator], members: int, *, device, dtype
) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """The authors' deterministic NN initialisation: hidden weights `(S·E × fan_in × fan_out)` from Keras 2.3.1's
    he_normal, N(0, σ²) truncated at ±2σ with σ = √(2 / fan_in) / 0.8796…, the output layer's weights Glorot
    uniform (their `Dense(D)` had Keras' default), all biases zero `(S·E × 1 × fan_out)`.

    Seed s draws all its members' weights, layer by layer, from `generators[s]` alone."""
    weights = []
    last = len(sizes) - 1
    for i, (fan_in, fan_out) in enumerate(sizes):
        if i < last:
            std = math.sqrt(2.0 / fan_in) / HE_NORMAL_STD_CORRECTION
            draws = [truncated_normal((members, fan_in, fan_out), std, g, dtype=dtype) for g in generators]
            weights.append(torch.cat(draws).to(device).requires_grad_())
        else:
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
    paper_hidden: ClassVar[Mapping[str, tuple[int, int]]] = {}
    """Its hidden layers in the paper profile, task → (layers, width): its column of the paper's Table 4. A task it
    does not list (a task of one's own) gives its own `Task.model_width`."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        if not self.config.hidden or any(w < 1 for w in self.config.hidden):
            raise ValueError(f"{type(self).__name__} needs hidden layer widths ≥ 1 in config.hidden, got {self.config.hidden}")
        self.generators = device_generators(self.generators, self.device)
        self.scalers: tuple[Standardizer, Standardizer] | None = None
        """(inputs, targets) standardisers, fitted on the last fit's data when config.standardize is on."""
        self.n_data = 0
        """Rows of the last fit (the N of the Bayesian regularisers under config.regularizer_n = 'rows')."""
        self.optimizer = None
        """The Adam state of the last fit (training.make_optimizer); under config.train.keep_optimizer the next fit
        continues it, else every fit starts a new one."""

    def state_dict(self) -> dict:
        """`DynamicsModel.state_dict`, with the scalers as (mean, std) pairs and the Adam state as its moments and
        step count (both None before the first fit)."""
        state = super().state_dict()
        state["scalers"] = None if self.scalers is None else [[s.mean, s.std] for s in self.scalers]
        opt = self.optimizer
        state["optimizer"] = None if opt is None else {"m": opt.m, "v": opt.v, "t": opt.t, "per_member": opt.per_member}
        return state

    def load_state_dict(self, state: dict) -> None:
        state = dict(state)
        scalers, optimizer = state.pop("scalers", None), state.pop("optimizer", None)
        super().load_state_dict({**state, "scalers": None, "optimizer": None})
        self.scalers = None
        if scalers is not None:
            dims = (self.in_dim, self.out_dim)
            check_fits(scalers, [[torch.empty(self.n_seeds, 1, d, device=self.device, dtype=self.dtype)] * 2
                                 for d in dims], "scalers")
            self.scalers = tuple(Standardizer(mean=mean, std=std) for mean, std in on_device(scalers, self.device))
        self.optimizer = None
        if optimizer is not None:
            # A new Adam over the restored parameters (it must update these very tensors), given the saved moments.
            opt = make_optimizer(self.parameters(), self.config.train)
            check_fits(optimizer, {"m": opt.m, "v": opt.v, "t": opt.t, "per_member": opt.per_member}, "optimizer")
            if optimizer["per_member"] != opt.per_member:
                raise ValueError(f"optimizer.per_member should be {opt.per_member} (train.keep_optimizer)")
            optimizer = on_device(optimizer, self.device)
            opt.m, opt.v, opt.t = list(optimizer["m"]), list(optimizer["v"]), optimizer["t"]
            self.optimizer = opt

    @classmethod
    def passes(cls, config: ModelConfig) -> int:
        """Networks each imagined row goes through (its members), for the cost and memory estimates."""
        return config.members

    @classmethod
    def draws_per_pass(cls, config: ModelConfig, in_dim: int) -> int:
        """Random numbers each pass of an imagined row draws (none here), for the cost estimate."""
        return 0

    @property
    def regularizer_rows(self) -> int:
        """N of the Bayesian regularisers (anchored ensemble, concrete dropout): the replay buffer's capacity under
        config.regularizer_n = 'capacity' (the authors' n_data = 2000), else the rows of the last fit."""
        if self.config.regularizer_n == "capacity":
            self.check_capacity()
            return self.capacity
        return self.n_data

    def check_capacity(self) -> None:
        """Raise ValueError if config.regularizer_n = 'capacity' but the model was not told the buffer's capacity."""
        if self.config.regularizer_n == "capacity" and self.capacity is None:
            raise ValueError(
                f"model.regularizer_n = 'capacity' needs the replay buffer's capacity, but {type(self).__name__} "
                "was built with capacity=None; pass capacity= (the loop passes buffer_size) or set "
                "model.regularizer_n=rows"
            )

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
        train_config = self.config.train
        if not (train_config.keep_optimizer and self.optimizer is not None and self.optimizer.per_member):
            self.optimizer = make_optimizer(self.parameters(), train_config)
        report = train(
            self.parameters(), self.objective, inputs, targets,
            members=self.members, generators=self.generators, config=train_config, optimizer=self.optimizer,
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
    population variance (over E, not E − 1) of the member means. `config.init` picks the initial weights,
    `config.loss_reduction` the MSE's reduction over outputs, `config.output_bias` whether the output layer has
    a bias (without one, `self.biases[-1]` is a constant zero that `parameters()` leaves out)."""

    state_attributes = ("weights", "biases", "n_data")
    heads: int = 1
    """Output blocks of out_dim each: 1 (the mean), or 2 (mean and log-variance: the probabilistic ensemble)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.sizes = layer_sizes(self.in_dim, self.config.hidden, self.heads * self.out_dim)
        self.weights, self.biases = self.initial_parameters()
        self._planning = None
        """`_planning_layers`' last result, with what it was made from (the scalers and parameters, their versions)."""
        if not self.config.output_bias:
            self.biases[-1] = torch.zeros_like(self.biases[-1], requires_grad=False)

    def initial_parameters(self) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        init = he_normal if self.config.init == "he_normal" else glorot_uniform
        return init(self.sizes, self.generators, self.members, device=self.device, dtype=self.dtype)

    def parameters(self) -> list[torch.Tensor]:
        if not self.config.output_bias:
            return [*self.weights, *self.biases[:-1]]
        return [*self.weights, *self.biases]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Every member's output `(S·E × B × out)` for `x (S × B × in)` (each seed's rows go to all its members) or
        for `x (S·E × B × in)` (each member its own rows, as member_order 'own' trains)."""
        s, b, d = x.shape
        if self.members > 1 and s == self.n_seeds:
            x = x.unsqueeze(1).expand(s, self.members, b, d).reshape(s * self.members, b, d)
        elif s != self.n_seeds * self.members:
            raise ValueError(f"inputs need a leading axis of S = {self.n_seeds} or S·E = {self.n_seeds * self.members}, "
                             f"got {tuple(x.shape)}")
        return mlp_forward(self.weights, self.biases, x)

    def objective(self, x: torch.Tensor, y: torch.Tensor, live: torch.Tensor) -> torch.Tensor:
        return self.mse(x, y)

    def mse(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """The paper's MSE per member `(S·E,)`: squared error summed (loss_reduction 'sum') or averaged ('mean') over
        output dimensions, averaged over rows. `x`, `y` are `(S × b × …)` (shared by a seed's members) or
        `(S·E × b × …)` (each member its own rows)."""
        if y.shape[0] == self.n_seeds:
            out = self.forward(x).view(self.n_seeds, self.members, *y.shape[1:])
            error = (out - y.unsqueeze(1)).square()
        else:
            error = (self.forward(x) - y).square()
        error = error.sum(dim=-1) if self.config.loss_reduction == "sum" else error.mean(dim=-1)
        return error.mean(dim=-1).flatten()

    def predict_standardized(self, x: torch.Tensor, *, variance: bool) -> Prediction:
        out = self.forward(x).view(self.n_seeds, self.members, x.shape[1], self.out_dim)
        if self.members == 1:
            return Prediction(out[:, 0], None, None)
        return Prediction(out.mean(dim=1), out.var(dim=1, correction=0) if variance else None, None)

    def imagine(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """`DynamicsModel.imagine` (the member mean fed back, H predictions), computed the planner's way
        (`_planning_layers`): feature-major, every layer one product `Wᵀ @ xᵀ` over all N sequences with its bias
        (and any standardisation) inside, written into buffers made once per call. Equal to the row-major `predict`
        path up to summation order; inputs are checked once, not at every step. (Splitting the sequences into
        blocks whose activations fit the L2 cache was tried: slower everywhere, up to 2.4× for the walkers'
        ensembles, whose narrower blocks the BLAS runs at a fraction of its rate; docs/benchmarks.md.)"""
        self.check_rollout(obs, actions)
        s, n, horizon, act_dim = actions.shape
        d = self.out_dim
        with torch.no_grad():
            first, hidden, last = self._planning_layers()
            # Step t's input, feature-major: [state_t, action_t, 1] (S × d+act+1 × N), all H + 1 of them in one
            # buffer, so that each step writes its prediction where the next step reads its state.
            inputs = torch.ones(s, horizon + 1, d + act_dim + 1, n, device=self.device, dtype=self.dtype)
            inputs[:, 0, :d] = obs[:, :, None]
            inputs[:, :horizon, d:-1] = actions.permute(0, 2, 3, 1)
            steps, states = inputs.unbind(1), inputs[:, :, :d].unbind(1)  # the views, made once
            # Each layer's activations, every member's rows `(S·E × h+1 × N)`; the first layer writes a seed's
            # members as one block, the last reads them side by side.
            first_out = torch.empty(s, first.shape[1], n, device=self.device, dtype=self.dtype)
            activations = [first_out.view(s * self.members, -1, n)]
            activations += [torch.empty(s * self.members, w.shape[1], n, device=self.device, dtype=self.dtype)
                            for w in hidden]
            last_in = activations[-1].view(s, -1, n)
            for t in range(horizon):
                torch.bmm(first, steps[t], out=first_out).relu_()
                for w, x, z in zip(hidden, activations, activations[1:]):
                    torch.bmm(w, x, out=z).relu_()
                torch.baddbmm(states[t], last, last_in, out=states[t + 1])  # s_{t+1} = s_t + Δ
            return inputs[:, 1:, :d].permute(0, 3, 1, 2).contiguous()

    def _planning_layers(self) -> tuple[torch.Tensor, list[torch.Tensor], torch.Tensor]:
        """The weights of `imagine`, transposed, each with its bias as one more input column that multiplies a row
        of ones; every hidden layer also has one more output row that carries the ones to the next layer (a zero
        weight row with bias 1, which the ReLU keeps at 1). So a layer is one product, no bias added apart.
        - first `(S × E·(h₁+1) × in+1)`: a seed's members stacked, as their inputs are the same;
        - hidden `(S·E × h'+1 × h+1)` each (outputs × inputs);
        - last `(S × out × E·(h+1))`: the members' hidden units side by side, each member's mean head divided by E,
          so that the product is the member mean.
        Standardisation, when on, is folded in: the first layer takes the inputs in the data's units, the last
        gives the change in the data's units. Made once per set of weights: kept until a parameter changes in
        place (training) or the scalers are refitted."""
        made_from = (self.scalers, *self.weights, *self.biases)
        key = [id(x) for x in made_from] + [p._version for p in made_from[1:]]
        if self._planning is None or self._planning[0] != key:
            self._planning = key, made_from, self._fold_layers()  # holding made_from keeps its ids its own
        return self._planning[2]

    def _fold_layers(self) -> tuple[torch.Tensor, list[torch.Tensor], torch.Tensor]:
        s, e, out = self.n_seeds, self.members, self.out_dim

        def carry_ones(w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:  # (P × in × h), (P × 1 × h) → (P × h+1 × in+1)
            top = torch.cat([w.mT, b.mT], dim=2)
            row = torch.zeros_like(top[:, :1])
            row[:, 0, -1] = 1
            return torch.cat([top, row], dim=1)

        with torch.no_grad():
            w0, b0 = self.weights[0], self.biases[0]
            w_last, b_last = self.weights[-1][..., :out], self.biases[-1][..., :out]
            if self.scalers is not None:  # per seed, so repeated for its members
                x_mean, x_std, y_mean, y_std = (t.repeat_interleave(e, dim=0)
                                                for scaler in self.scalers for t in (scaler.mean, scaler.std))
                w0 = w0 / x_std.mT
                b0 = b0 - (x_mean / x_std) @ self.weights[0]
                w_last, b_last = w_last * y_std, b_last * y_std + y_mean
            first = carry_ones(w0, b0).reshape(s, -1, self.in_dim + 1)
            hidden = [carry_ones(w, b) for w, b in zip(self.weights[1:-1], self.biases[1:-1])]
            head = torch.cat([w_last.mT, b_last.mT], dim=2) / e
            last = head.reshape(s, e, out, -1).transpose(1, 2).reshape(s, out, -1)
        return first, hidden, last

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
    """One MLP per seed trained on the MSE (the paper's Deterministic NN); no uncertainty. The authors' code:
    init 'he_normal', loss_reduction 'mean'."""

    settings = ("hidden", "standardize", "init", "loss_reduction", "output_bias", "train")
    paper_hidden = {"pendulum": (2, 32), "inverted_pendulum": (2, 40), "inverted_double_pendulum": (2, 100),
                    "reacher": (2, 200), "hopper": (3, 250), "half_cheetah": (3, 250)}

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
    Deterministic Ensemble). Under member_order 'shared' (default) all members of a seed see the same minibatch
    order, so initialisation alone makes them differ, as in the paper's §3; under 'own' (the authors' code, one
    Keras fit per member) each member also has its own order. The authors' code: init 'he_normal',
    loss_reduction 'mean', member_order 'own'."""

    settings = ("hidden", "members", "standardize", "init", "loss_reduction", "output_bias", "train")
    paper_hidden = DeterministicNN.paper_hidden


class AnchoredEnsemble(_Ensemble):
    """Anchored ensembling (Pearce et al. 2020): E MLPs, each pulled toward its own anchor drawn from the prior.

    Reading of DESIGN §2 (as the authors' PNN.py): the prior is N(0, σ²) per parameter with σ² = 20 / in_dim for
    the first layer's weights and biases and σ² = 1 / fan_in (the width of the layer below) for every later
    layer's weights and biases; the loss per member is
        MSE + Σ_tensors λ_l ‖θ_l − θ_anc,l‖² / N
    over the trainable tensors, with the options (the authors' PNN.py first, our default second):
    - `anchor_lambda`: λ_l = data_noise / (out_dim · σ²_l) ('per_output', their `data_noise/(D*W_var)`) or
      data_noise / σ²_l ('plain', Pearce et al.'s formula);
    - `regularizer_n`: N = the replay buffer's capacity ('capacity', their n_data = 2000) or the rows of the fit
      ('rows');
    - `anchor_init`: each member starts at a second, independent draw from the prior ('separate': they draw the
      anchor, then the initial value, of every tensor) or at its anchor ('anchor', Pearce et al.'s recipe);
    - `output_bias`: their output layer has none (False): it is neither drawn, trained nor regularised;
    - `loss_reduction`: their MSE is Keras' mean over output dimensions ('mean'), ours the sum ('sum').
    `init` is ignored. Each seed draws its members' anchors (and initial values), tensor by tensor (layer by
    layer, weights before biases), from its own generator; `anchors` lines up with `parameters()`.
    """

    settings = ("hidden", "members", "standardize", "anchor_data_noise", "anchor_lambda", "anchor_init",
                "output_bias", "regularizer_n", "loss_reduction", "train")
    paper_hidden = {"pendulum": (2, 40), "inverted_pendulum": (2, 40), "inverted_double_pendulum": (2, 100),
                    "reacher": (2, 200), "hopper": (2, 500), "half_cheetah": (2, 500)}

    FIRST_LAYER_PRIOR_SCALE = 20.0
    state_attributes = (*_StackedMLP.state_attributes, "anchors")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.check_capacity()  # now, not at the first fit

    @property
    def anchor_lambdas(self) -> list[float]:
        """λ_l of every tensor of `parameters()`, in its order (the layers' weights, then their trained biases)."""
        noise = self.config.anchor_data_noise
        if self.config.anchor_lambda == "plain":
            per_layer = [noise / var for var in self.prior_var]
        else:
            per_layer = [noise / (self.out_dim * var) for var in self.prior_var]
        return [*per_layer, *per_layer][: len(self.parameters())]

    def initial_parameters(self) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        self.prior_var = [
            self.FIRST_LAYER_PRIOR_SCALE / fan_in if i == 0 else 1.0 / fan_in for i, (fan_in, _) in enumerate(self.sizes)
        ]
        separate = self.config.anchor_init == "separate"
        last = len(self.sizes) - 1
        weights, biases, start_weights, start_biases = [], [], [], []
        for i, ((fan_in, fan_out), var) in enumerate(zip(self.sizes, self.prior_var)):
            std = math.sqrt(var)
            for shape, out, start in (((fan_in, fan_out), weights, start_weights), ((1, fan_out), biases, start_biases)):
                if out is biases and i == last and not self.config.output_bias:
                    continue  # no output bias: nothing to draw (the caller sets the constant zero)
                for target in (out, start) if separate else (out,):
                    draws = [torch.randn(self.members, *shape, generator=g, device=g.device, dtype=self.dtype) for g in self.generators]
                    target.append(torch.cat(draws).to(self.device) * std)
        if not self.config.output_bias:
            for target in (biases, start_biases) if separate else (biases,):
                target.append(torch.zeros(self.n_seeds * self.members, 1, self.out_dim, device=self.device, dtype=self.dtype))
        trained_biases = biases if self.config.output_bias else biases[:-1]
        self.anchors = [p.clone() for p in (*weights, *trained_biases)]
        if separate:
            weights, biases = start_weights, start_biases
        return [w.requires_grad_() for w in weights], [b.requires_grad_() for b in biases]

    def objective(self, x: torch.Tensor, y: torch.Tensor, live: torch.Tensor) -> torch.Tensor:
        penalty = sum(
            g * (p - anchor).square().flatten(1).sum(dim=1)
            for g, p, anchor in zip(self.anchor_lambdas, self.parameters(), self.anchors)
        )
        return self.mse(x, y) + penalty / self.regularizer_rows

