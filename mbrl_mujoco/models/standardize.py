"""Per-seed, per-dimension standardisation of model inputs and targets, shared by every model that offers it.

    scaler = Standardizer.fit(targets)            # targets (S × N × d): statistics per seed and dimension
    z = scaler.encode(targets)                    # what the model trains on
    mean = scaler.decode(z_mean)                  # back to the data's units
    var = scaler.decode_variance(z_var)           # variances scale by std²

`Standardizer.identity(...)` is the no-op used when standardisation is off, so callers never branch on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class Standardizer:
    """An affine map `z = (x − mean) / std` with `mean`, `std` of shape `(S × 1 × d)` (one row per seed)."""

    mean: torch.Tensor
    std: torch.Tensor

    MIN_STD = 1e-6
    """Dimensions whose spread is below this (e.g. a constant observation) keep their scale: std is set to 1."""

    @classmethod
    def fit(cls, data: torch.Tensor) -> Standardizer:
        """Statistics of `data (S × N × d)` over its rows, per seed and dimension (population std)."""
        if data.dim() != 3 or data.shape[1] == 0:
            raise ValueError(f"Standardizer.fit needs data of shape (S × N × d) with N ≥ 1, got {tuple(data.shape)}")
        mean = data.mean(dim=1, keepdim=True)
        std = data.std(dim=1, keepdim=True, correction=0)
        return cls(mean=mean, std=torch.where(std < cls.MIN_STD, torch.ones_like(std), std))

    @classmethod
    def identity(cls, n_seeds: int, dim: int, *, device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32):
        """The map that changes nothing, for `n_seeds` seeds of `dim` dimensions."""
        zeros = torch.zeros(n_seeds, 1, dim, device=device, dtype=dtype)
        return cls(mean=zeros, std=torch.ones_like(zeros))

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """`(x − mean) / std` for `x (S × B × d)`."""
        return (x - self.mean) / self.std

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """`z · std + mean`: a standardised value (e.g. a predicted mean) back in the data's units."""
        return torch.addcmul(self.mean, z, self.std)

    def decode_variance(self, v: torch.Tensor | None) -> torch.Tensor | None:
        """A variance in standardised units back in the data's units (`v · std²`); None stays None."""
        return None if v is None else v * self.std.square()
