"""Concrete dropout NN (Gal, Hron & Kendall 2017): learnt dropout rates, heteroscedastic mean and log-variance heads.

The layout follows the authors' reference implementation (the Keras notebook the paper cites): a concrete-dropout
layer in front of every dense layer (also in front of the first, on the raw inputs), and two heads, mean and
log-variance, each with its own dropout layer on the last hidden activations. Every dropout layer has one learnt
rate p = sigmoid(p_logit), initialised at 0.1, and a relaxed Bernoulli mask of temperature 0.1:

    keep = 1 − sigmoid((logit p + logit u) / t),  u ~ U(0, 1) per unit and row,   h ← h · keep / (1 − p)

The regulariser of each layer, added to the heteroscedastic NLL, is
    l²/N · ‖W‖² / (1 − p)  +  2/N · fan_in · (p log p + (1 − p) log(1 − p)),   l = 1e-4,
with N (`config.regularizer_n`) the replay buffer's capacity ('capacity': the authors' code passes
n_data = replay_buffer = 2000) or the rows of the fit ('rows', default). The NLL is
    Σ_outputs (exp(−log σ²) (y − μ)² + log σ²)
averaged over rows: summed over outputs as the authors' `K.sum(..., -1)` (`loss_reduction` 'sum', the default
and theirs), or averaged over them under 'mean'.

Prediction runs T = config.mc_samples passes as one batched call: the queries are replicated T times along the
row axis. `config.dropout_masks` picks the masks:
- 'per_pass' (default): each pass draws one set of masks shared by all its rows, i.e. pass k is one sampled
  network applied to every query. Each query's T predictions have the same distribution as under 'per_row';
  sharing the masks makes the planner compare its 500 sequences under the same T networks, and cuts the random
  numbers drawn per prediction from T·B·width to T·width per layer, which was most of the cost of a planning
  step on the CPU.
- 'per_row' (the authors' code: Keras draws noise of the input's shape at every `predict` call): each of the
  T·B rows draws its own masks, so identical queries get different samples even within a pass.
The masks at prediction time are the same relaxed (continuous) masks as in training, as the reference
implementation's MC-dropout mode uses; all masks come from the seed's generator. Training draws a mask per row,
as the reference does. `init` and `output_bias` do not apply (the reference's Dense layers keep Keras' Glorot
uniform default and their biases).
"""

from __future__ import annotations

import math

import torch

from mbrl_mujoco.config import ModelConfig
from mbrl_mujoco.models.base import Prediction
from mbrl_mujoco.models.mlp import NeuralModel, glorot_uniform, layer_sizes


class ConcreteDropoutNN(NeuralModel):
    """S concrete-dropout MLPs (one per seed) with mean and log-variance heads, trained on the Gaussian NLL.

    Prediction: mean of the T means; epistemic = population variance of the T means; aleatoric = mean of the T
    variances exp(log-variance). The authors' code: regularizer_n 'capacity', dropout_masks 'per_row' (and
    loss_reduction 'sum', the default).
    """

    settings = ("hidden", "standardize", "mc_samples", "regularizer_n", "dropout_masks", "loss_reduction", "train")
    paper_hidden = {"pendulum": (2, 100), "inverted_pendulum": (2, 100), "inverted_double_pendulum": (2, 200),
                    "reacher": (2, 500), "hopper": (3, 1024), "half_cheetah": (3, 1024)}

    members = 1
    P_INIT = 0.1
    TEMPERATURE = 0.1
    LENGTH_SCALE = 1e-4
    EPS = 1e-7
    state_attributes = ("weights", "biases", "p_logit", "n_data")
    """The reference's guard inside its logarithms (Keras' epsilon)."""

    @classmethod
    def passes(cls, config: ModelConfig) -> int:
        return config.mc_samples

    @classmethod
    def draws_per_pass(cls, config: ModelConfig, in_dim: int) -> int:
        """Under 'per_row' a mask draw for every input of the layers a mean prediction passes."""
        return in_dim + sum(config.hidden) if config.dropout_masks == "per_row" else 0

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        if self.config.mc_samples < 1:
            raise ValueError(f"concrete dropout needs config.mc_samples ≥ 1, got {self.config.mc_samples}")
        body = layer_sizes(self.in_dim, self.config.hidden, self.out_dim)[:-1]
        head = (self.config.hidden[-1], self.out_dim)
        self.sizes = [*body, head, head]  # hidden layers, mean head, log-variance head
        self.weights, self.biases = glorot_uniform(self.sizes, self.generators, 1, device=self.device, dtype=self.dtype)
        init = math.log(self.P_INIT) - math.log1p(-self.P_INIT)
        self.p_logit = torch.full((self.n_seeds, len(self.sizes)), init, device=self.device, dtype=self.dtype)
        self.p_logit.requires_grad_()
        self._fan_in = torch.tensor([fan_in for fan_in, _ in self.sizes], device=self.device, dtype=self.dtype)
        self.check_capacity()

    @property
    def dropout_rates(self) -> torch.Tensor:
        """Learnt dropout rates `(S × layers)`: hidden layers in order, then the mean head, then the log-variance head."""
        return torch.sigmoid(self.p_logit.detach())

    def parameters(self) -> list[torch.Tensor]:
        return [*self.weights, *self.biases, self.p_logit]

    def forward(
        self, x: torch.Tensor, live: list[bool], *, variance: bool, passes: int | None = None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Mean and log-variance `(S × R × out)` for `x (S × R × in)`; masks are drawn for the seeds where `live` is
        true (others get the mask of u = ½). Without `passes` every row has its own masks (training, and prediction
        under dropout_masks 'per_row'); with it the rows are `passes` equal blocks and each block shares one set of
        masks (prediction under 'per_pass'). No log-variance when not `variance`."""
        p = torch.sigmoid(self.p_logit)
        logit_p = torch.log(p + self.EPS) - torch.log(1 - p + self.EPS)
        scale = 1 / (1 - p)
        n_hidden = len(self.config.hidden)
        h = x
        for layer in range(n_hidden):
            h = self._dense(h, layer, logit_p, scale, live, passes, in_place=layer > 0)  # never overwrite the caller's x
            h = torch.relu(h) if torch.is_grad_enabled() else h.relu_()
        # The log-variance head needs h after the mean head has used it.
        mean = self._dense(h, n_hidden, logit_p, scale, live, passes, in_place=not variance)
        if not variance:
            return mean, None
        return mean, self._dense(h, n_hidden + 1, logit_p, scale, live, passes, in_place=True)

    def _dense(self, h, layer: int, logit_p, scale, live: list[bool], passes: int | None, *, in_place: bool):
        """Dense layer `layer` applied to `h · keep / (1 − p)`, with the relaxed Bernoulli keep-mask of its dropout
        layer (one per row, or one per block of rows when `passes` is given); `in_place` allows overwriting h when
        no graph is recorded."""
        weight, bias = self.weights[layer], self.biases[layer]
        n_seeds, rows, width = h.shape
        if passes is not None:
            h = h.view(n_seeds, passes, rows // passes, width)
            noise = torch.empty(n_seeds, passes, 1, width, device=h.device, dtype=h.dtype)
        else:
            noise = torch.empty_like(h)
        for s, (g, on) in enumerate(zip(self.generators, live)):
            if on:
                noise[s].uniform_(generator=g)
            else:
                noise[s].fill_(0.5)
        per_seed = (-1,) + (1,) * (noise.dim() - 1)  # broadcast over rows (and passes), per seed
        shift = logit_p[:, layer].view(per_seed)
        # 1/(1 − p) goes on the smaller operand: the weights when the rows outnumber the outputs (prediction,
        # T·B rows), the activations otherwise (training minibatches of 32 rows against 1024-wide layers).
        factor = scale[:, layer].view(per_seed)
        on_weights = rows > weight.shape[2]
        if torch.is_grad_enabled():
            keep = torch.sigmoid(-(torch.logit(noise, eps=self.EPS) + shift) / self.TEMPERATURE)
            dropped = h * keep if on_weights else h * (keep * factor)
        else:
            # Prediction: the same formula in place, as few passes as possible over the largest tensors of the pass.
            torch.logit(noise, eps=self.EPS, out=noise)
            keep = torch.add(shift / -self.TEMPERATURE, noise, alpha=-1 / self.TEMPERATURE, out=noise).sigmoid_()
            if not on_weights:
                keep.mul_(factor)
            dropped = h.mul_(keep) if in_place else h * keep
        weight = weight * factor.view(-1, 1, 1) if on_weights else weight
        return torch.baddbmm(bias, dropped.view(n_seeds, rows, width), weight)

    def regularizer(self) -> torch.Tensor:
        """The concrete-dropout regulariser per seed `(S,)`, summed over the dropout layers."""
        n = self.regularizer_rows
        p = torch.sigmoid(self.p_logit)
        weight_sq = torch.stack([(w * w).flatten(1).sum(dim=1) for w in self.weights], dim=1)  # w * w: faster backward than square()
        weight_term = (self.LENGTH_SCALE**2 / n) * weight_sq / (1 - p)
        entropy_term = (2.0 / n) * self._fan_in * (p * torch.log(p) + (1 - p) * torch.log1p(-p))
        return (weight_term + entropy_term).sum(dim=1)

    def objective(self, x: torch.Tensor, y: torch.Tensor, live: torch.Tensor) -> torch.Tensor:
        """Heteroscedastic Gaussian NLL (summed or, under loss_reduction 'mean', averaged over outputs; averaged over
        rows; no constant) plus the regulariser."""
        mean, log_var = self.forward(x, live.tolist(), variance=True)
        nll = torch.exp(-log_var) * (y - mean).square() + log_var
        nll = nll.sum(dim=-1) if self.config.loss_reduction == "sum" else nll.mean(dim=-1)
        return nll.mean(dim=-1) + self.regularizer()

    def predict_standardized(self, x: torch.Tensor, *, variance: bool) -> Prediction:
        s, b, _ = x.shape
        t = self.config.mc_samples
        passes = t if self.config.dropout_masks == "per_pass" else None  # None: every one of the T·B rows its own masks
        mean, log_var = self.forward(x.repeat(1, t, 1), [True] * s, variance=variance, passes=passes)
        mean = mean.view(s, t, b, self.out_dim)
        if not variance:
            return Prediction(mean.mean(dim=1), None, None)
        aleatoric = log_var.exp_().view(s, t, b, self.out_dim).mean(dim=1)
        return Prediction(mean.mean(dim=1), mean.var(dim=1, correction=0), aleatoric)
