"""Ridge regression of the observation change on [observation, action, 1]: a linear dynamics model."""

from __future__ import annotations

import numpy as np
import torch

from mbrl_mujoco.models import DynamicsModel, FitReport, Prediction


class Ridge(DynamicsModel):
    """One closed-form ridge fit per seed, batched over the seed axis; no uncertainty (a deterministic model).

    It reads none of `ModelConfig`'s fields (`settings = ()`), so `--set model.hidden=...` is refused for it.
    Each fit solves from scratch on the whole buffer, which is its warm start: the answer does not depend on the
    previous one.
    """

    settings = ()
    label = "Ridge regression (example)"
    state_attributes = ("weights",)
    """What changes as it learns, saved in bench's checkpoints (unset before the first fit, which is fine)."""
    penalty = 1e-3
    """The ridge penalty λ on every weight, bias included, so that the solve is well posed on few rows."""

    def fit(self, inputs: torch.Tensor, targets: torch.Tensor) -> FitReport:
        """Weights `(S × in_dim+1 × out_dim)` from `inputs (S × N × in_dim)` and `targets (S × N × out_dim)`."""
        self.check_fit_data(inputs, targets)  # ValueError on wrong shapes, NaN or no rows
        x = _features(inputs)
        gram = x.mT @ x + self.penalty * torch.eye(x.shape[-1], dtype=x.dtype, device=x.device)
        self.weights = torch.linalg.solve(gram, x.mT @ targets)
        loss = ((x @ self.weights - targets) ** 2).mean(dim=(1, 2)).cpu().numpy()
        # No rows are held out, so there is no validation loss: NaN is "not measured" (the FitReport contract).
        return FitReport(epochs=np.ones(self.n_seeds, dtype=int), train_loss=loss,
                         val_loss=np.full(self.n_seeds, np.nan))

    def predict(self, inputs: torch.Tensor, *, variance: bool = True) -> Prediction:
        """The predicted change `(S × B × out_dim)` for `inputs (S × B × in_dim)`."""
        self.check_queries(inputs)
        return Prediction(mean=_features(inputs) @ self.weights, epistemic=None, aleatoric=None)


def _features(inputs: torch.Tensor) -> torch.Tensor:
    """`inputs (S × N × d)` with a column of ones: `(S × N × d+1)`."""
    return torch.cat([inputs, torch.ones_like(inputs[..., :1])], dim=-1)
