"""Concrete dropout NN (Gal, Hron & Kendall 2017): learnt dropout rates, heteroscedastic mean and log-variance heads.

The layout follows the authors' reference implementation (the Keras notebook the paper cites): a concrete-dropout
layer in front of every dense layer (also in front of the first, on the raw inputs), and two heads, mean and
log-variance, each with its own dropout layer on the last hidden activations. Every dropout layer has one learnt
rate p = sigmoid(p_logit), initialised at 0.1, and a relaxed Bernoulli mask of temperature 0.1:

    keep = 1 − sigmoid((logit p + logit u) / t),  u ~ U(0, 1) per unit and row,   h ← h · keep / (1 − p)

The regulariser of each layer, added to the heteroscedastic NLL, is
    l²/N · ‖W‖² / (1 − p)  +  2/N · fan_in · (p log p + (1 − p) log(1 − p)),   l = 1e-4, N = rows of the fit.

Prediction runs T = config.mc_samples passes as one batched call: the queries are replicated T times along the
row axis, each row with its own masks. The masks at prediction time are the same relaxed (continuous) masks as in
training, as the reference implementation's MC-dropout mode uses; all masks come from the seed's generator.
"""

from __future__ import annotations

import math

import torch

from mbrl_mujoco.models.base import Prediction
from mbrl_mujoco.models.mlp import NeuralModel, glorot_uniform, layer_sizes


class ConcreteDropoutNN(NeuralModel):
    """S concrete-dropout MLPs (one per seed) with mean and log-variance heads, trained on the Gaussian NLL.

    Prediction: mean of the T means; epistemic = population variance of the T means; aleatoric = mean of the T
    variances exp(log-variance).
    """

    members = 1
    P_INIT = 0.1
    TEMPERATURE = 0.1
    LENGTH_SCALE = 1e-4
    EPS = 1e-7
    """The reference's guard inside its logarithms (Keras' epsilon)."""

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

    @property
    def dropout_rates(self) -> torch.Tensor:
        """Learnt dropout rates `(S × layers)`: hidden layers in order, then the mean head, then the log-variance head."""
        return torch.sigmoid(self.p_logit.detach())

    def parameters(self) -> list[torch.Tensor]:
        return [*self.weights, *self.biases, self.p_logit]

    def forward(self, x: torch.Tensor, live: list[bool], *, variance: bool) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Mean and log-variance `(S × R × out)` of one stochastic pass per row of `x (S × R × in)`; masks are drawn
        for the seeds where `live` is true (others get the mask of u = ½). No log-variance when not `variance`."""
        p = torch.sigmoid(self.p_logit)
        logit_p = torch.log(p + self.EPS) - torch.log(1 - p + self.EPS)
        scale = 1 / (1 - p)
        n_hidden = len(self.config.hidden)
        h = x
        for layer in range(n_hidden):
            h = self._dense(h, layer, logit_p, scale, live, in_place=layer > 0)  # never overwrite the caller's x
            h = torch.relu(h) if torch.is_grad_enabled() else h.relu_()
        # The log-variance head needs h after the mean head has used it.
        mean = self._dense(h, n_hidden, logit_p, scale, live, in_place=not variance)
        if not variance:
            return mean, None
        return mean, self._dense(h, n_hidden + 1, logit_p, scale, live, in_place=True)

    def _dense(self, h, layer: int, logit_p, scale, live: list[bool], *, in_place: bool) -> torch.Tensor:
        """Dense layer `layer` applied to `h · keep / (1 − p)`, with the relaxed Bernoulli keep-mask of its dropout
        layer; `in_place` allows overwriting h when no graph is recorded."""
        weight, bias = self.weights[layer], self.biases[layer]
        noise = torch.empty_like(h)
        for s, (g, on) in enumerate(zip(self.generators, live)):
            if on:
                noise[s].uniform_(generator=g)
            else:
                noise[s].fill_(0.5)
        shift = logit_p[:, layer].view(-1, 1, 1)
        # 1/(1 − p) goes on the smaller operand: the weights when the rows outnumber the outputs (prediction,
        # T·B rows), the activations otherwise (training minibatches of 32 rows against 1024-wide layers).
        factor = scale[:, layer].view(-1, 1, 1)
        on_weights = h.shape[1] > weight.shape[2]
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
        return torch.baddbmm(bias, dropped, weight * factor if on_weights else weight)

    def regularizer(self) -> torch.Tensor:
        """The concrete-dropout regulariser per seed `(S,)`, summed over the dropout layers."""
        n = self.n_data
        p = torch.sigmoid(self.p_logit)
        weight_sq = torch.stack([(w * w).flatten(1).sum(dim=1) for w in self.weights], dim=1)  # w * w: faster backward than square()
        weight_term = (self.LENGTH_SCALE**2 / n) * weight_sq / (1 - p)
        entropy_term = (2.0 / n) * self._fan_in * (p * torch.log(p) + (1 - p) * torch.log1p(-p))
        return (weight_term + entropy_term).sum(dim=1)

    def objective(self, x: torch.Tensor, y: torch.Tensor, live: torch.Tensor) -> torch.Tensor:
        """Heteroscedastic Gaussian NLL (summed over outputs, averaged over rows; no constant) plus the regulariser."""
        mean, log_var = self.forward(x, live.tolist(), variance=True)
        nll = (torch.exp(-log_var) * (y - mean).square() + log_var).sum(dim=-1).mean(dim=-1)
        return nll + self.regularizer()

    def predict_standardized(self, x: torch.Tensor, *, variance: bool) -> Prediction:
        s, b, _ = x.shape
        t = self.config.mc_samples
        mean, log_var = self.forward(x.repeat(1, t, 1), [True] * s, variance=variance)
        mean = mean.view(s, t, b, self.out_dim)
        if not variance:
            return Prediction(mean.mean(dim=1), None, None)
        aleatoric = log_var.exp_().view(s, t, b, self.out_dim).mean(dim=1)
        return Prediction(mean.mean(dim=1), mean.var(dim=1, correction=0), aleatoric)
