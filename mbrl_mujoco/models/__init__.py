"""Dynamics models behind one protocol, and their registry."""

from __future__ import annotations

from mbrl_mujoco.models.base import DynamicsModel, FitReport, ModelDiverged, Prediction
from mbrl_mujoco.models.concrete_dropout import ConcreteDropoutNN
from mbrl_mujoco.models.gp import GaussianProcess
from mbrl_mujoco.models.mlp import AnchoredEnsemble, DeterministicEnsemble, DeterministicNN
from mbrl_mujoco.models.oracle import Oracle

MODELS: dict[str, type[DynamicsModel]] = {
    "det_nn": DeterministicNN,
    "det_ensemble": DeterministicEnsemble,
    "concrete_dropout": ConcreteDropoutNN,
    "anchored_ensemble": AnchoredEnsemble,
    "gp": GaussianProcess,
    "oracle": Oracle,
}
MODEL_NAMES = tuple(MODELS)
LEARNT_MODELS = tuple(name for name, cls in MODELS.items() if cls is not Oracle)
"""The paper's five models; the oracle is our upper bound."""


def model_class(name: str) -> type[DynamicsModel]:
    """The class registered as `name` (one of MODEL_NAMES)."""
    if name not in MODELS:
        raise ValueError(f"unknown model {name!r}; valid models: {', '.join(MODEL_NAMES)}")
    return MODELS[name]


__all__ = ["LEARNT_MODELS", "MODELS", "MODEL_NAMES", "DynamicsModel", "FitReport", "ModelDiverged", "Prediction",
           "model_class"]
