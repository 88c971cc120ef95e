"""The training loop shared by the NN-based models: minibatch Adam with per-member early stopping (DESIGN §2).

A model hands over its parameters, every one stacked over a leading axis of P = S·E members (seed-major: member
`s·E + e` is seed s's e-th member), and an objective giving one loss per member. Because the total loss is the
plain sum of the members' losses, each member's gradient is its own; Adam keeps per-element moments; and a member
that has stopped early is masked out of every later update. So training S·E members in one batched call gives
each member exactly what it would get alone, which `tests/test_training.py` checks.

Choices where the paper and DESIGN are silent (all documented in the README text of issue 3):
- validation split: a fresh 10 % of the rows per fit, drawn per seed from that seed's generator;
- minibatch order: one permutation per seed and epoch from the seed's generator, shared by the seed's members;
- optimiser: a new Adam per fit (the weights persist across fits, the moments do not);
- early stopping monitors the validation objective (data loss plus any regulariser, as Keras' `val_loss` does)
  and always restores each member's best weights, also when the epoch budget ends first;
- a seed whose members have all stopped draws nothing more from its generator, so its stream does not depend
  on which other seeds trained beside it.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np
import torch

from mbrl_mujoco.config import TrainConfig
from mbrl_mujoco.models.base import FitReport, ModelDiverged

Objective = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]
"""`objective(x (S × b × in), y (S × b × out), live (S,) bool) -> loss (P,)`: one loss per member. `live` says
which seeds still train; the objective may draw from those seeds' generators only (the others' losses are ignored)."""

_ADAM_BETAS = (0.9, 0.999)
_ADAM_EPS = 1e-7
"""Keras' Adam epsilon; torch's default is 1e-8."""


def train(
    params: Sequence[torch.Tensor],
    objective: Objective,
    inputs: torch.Tensor,
    targets: torch.Tensor,
    *,
    members: int,
    generators: Sequence[torch.Generator],
    config: TrainConfig,
) -> FitReport:
    """Fit `params` (each `(S·E × …)`, requires_grad) in place on `inputs (S × N × in)`, `targets (S × N × out)`.

    Returns the FitReport with arrays `(S × E)`: epochs each member trained, its training loss (mean over that
    epoch's minibatches) and validation loss at its best epoch (with `config.val_fraction` 0 the training loss is
    monitored instead). Raises ModelDiverged naming every seed/member whose loss or parameters became non-finite
    while it was still training.
    """
    n_seeds, n_rows = inputs.shape[0], inputs.shape[1]
    n_members = n_seeds * members
    device = inputs.device
    for p in params:
        if p.shape[0] != n_members:
            raise ValueError(f"every parameter needs a leading axis of S·E = {n_members} members, got {tuple(p.shape)}")

    # Validation split, per seed from its own stream.
    n_val = min(n_rows - 1, max(1, round(config.val_fraction * n_rows))) if config.val_fraction > 0 else 0
    split = torch.stack([torch.randperm(n_rows, generator=g, device=g.device) for g in generators]).to(device)
    rows = torch.arange(n_seeds, device=device)[:, None]
    x_val, y_val = inputs[rows, split[:, :n_val]], targets[rows, split[:, :n_val]]
    x_train, y_train = inputs[rows, split[:, n_val:]], targets[rows, split[:, n_val:]]
    n_train = n_rows - n_val

    adam = _MaskedAdam(params, lr=config.lr)
    best = [p.detach().clone() for p in params]
    best_val = torch.full((n_members,), math.inf, device=device, dtype=inputs.dtype)
    best_train = torch.full_like(best_val, math.nan)
    waited = torch.zeros(n_members, dtype=torch.long, device=device)
    epochs = torch.zeros(n_members, dtype=torch.long, device=device)
    active = torch.ones(n_members, dtype=torch.bool, device=device)

    for _ in range(config.max_epochs):
        live = active.view(n_seeds, members).any(dim=1)
        live_list = live.tolist()
        order = torch.stack([
            torch.randperm(n_train, generator=g, device=g.device).to(device) if on else torch.arange(n_train, device=device)
            for g, on in zip(generators, live_list)
        ])
        train_sum = torch.zeros(n_members, device=device, dtype=inputs.dtype)
        for start in range(0, n_train, config.batch_size):
            idx = order[:, start : start + config.batch_size]
            loss = objective(x_train[rows, idx], y_train[rows, idx], live)
            grads = torch.autograd.grad(loss.sum(), params)
            adam.step(grads, active)
            train_sum += loss.detach() * idx.shape[1]
        train_loss = train_sum / n_train
        with torch.no_grad():
            val_loss = objective(x_val, y_val, live) if n_val else train_loss
        epochs += active
        _check_diverged(params, train_loss, val_loss, active, members)

        improved = active & (val_loss < best_val)
        best_val = torch.where(improved, val_loss, best_val)
        best_train = torch.where(improved, train_loss, best_train)
        for keep, p in zip(best, params):
            keep[improved] = p.detach()[improved]
        waited = torch.where(improved, 0, waited + active.long())
        active &= waited < config.patience
        if not active.any():
            break

    with torch.no_grad():
        for keep, p in zip(best, params):
            p.copy_(keep)
    shape = (n_seeds, members)
    return FitReport(
        epochs=epochs.view(shape).cpu().numpy(),
        train_loss=best_train.view(shape).cpu().numpy(),
        val_loss=best_val.view(shape).cpu().numpy(),
    )


def _check_diverged(params, train_loss, val_loss, active, members) -> None:
    """Raise ModelDiverged naming the still-training members whose loss or parameters are not finite."""
    bad = ~(torch.isfinite(train_loss) & torch.isfinite(val_loss))
    for p in params:
        bad |= ~torch.isfinite(p.detach().flatten(1)).all(dim=1)
    bad &= active
    if bad.any():
        rows = np.flatnonzero(bad.cpu().numpy())
        names = ", ".join(f"seed {i // members}" + (f" member {i % members}" if members > 1 else "") for i in rows)
        raise ModelDiverged(f"training diverged (non-finite loss or parameters) for {names}; "
                            "lower the learning rate or check the data's scale")


class _MaskedAdam:
    """Adam with Keras' update (the authors trained with Keras: epsilon 1e-7 added to the uncorrected √v, the bias
    corrections folded into the step size) over stacked member parameters; members outside `active` stay as
    they are."""

    def __init__(self, params: Sequence[torch.Tensor], *, lr: float):
        self.params, self.lr, self.t = list(params), lr, 0
        self.m = [torch.zeros_like(p) for p in self.params]
        self.v = [torch.zeros_like(p) for p in self.params]

    @torch.no_grad()
    def step(self, grads: Sequence[torch.Tensor], active: torch.Tensor) -> None:
        # Every active member has taken the same number of steps (members only ever leave), so one count serves.
        self.t += 1
        b1, b2 = _ADAM_BETAS
        step_size = self.lr * math.sqrt(1 - b2**self.t) / (1 - b1**self.t)
        # Multi-tensor (_foreach) ops, as torch.optim's Adam uses: one call per step for all parameters, which is
        # what matters for the small networks, where per-op overhead dominates.
        torch._foreach_lerp_(self.m, grads, 1 - b1)
        torch._foreach_mul_(self.v, b2)
        torch._foreach_addcmul_(self.v, grads, grads, value=1 - b2)
        denom = torch._foreach_sqrt(self.v)
        torch._foreach_add_(denom, _ADAM_EPS)
        update = torch._foreach_div(self.m, denom)
        if not bool(active.all()):
            # where, not a product: a stopped member's gradient may be non-finite, and 0 · nan is nan.
            update = [torch.where(active.view(-1, *([1] * (u.dim() - 1))), u, 0.0) for u in update]
        torch._foreach_add_(self.params, update, alpha=-step_size)
