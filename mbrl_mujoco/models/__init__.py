"""Dynamics models behind one protocol, and their registry."""

from __future__ import annotations

from mbrl_mujoco.models.base import DynamicsModel, FitReport, ModelDiverged, Prediction
from mbrl_mujoco.models.concrete_dropout import ConcreteDropoutNN
from mbrl_mujoco.models.gp import GaussianProcess
from mbrl_mujoco.models.mlp import AnchoredEnsemble, DeterministicEnsemble, DeterministicNN
from mbrl_mujoco.models.oracle import Oracle
from mbrl_mujoco.models.prob_ensemble import ProbabilisticEnsemble

MODELS: dict[str, type[DynamicsModel]] = {
    "det_nn": DeterministicNN,
    "det_ensemble": DeterministicEnsemble,
    "concrete_dropout": ConcreteDropoutNN,
    "anchored_ensemble": AnchoredEnsemble,
    "prob_ensemble": ProbabilisticEnsemble,
    "gp": GaussianProcess,
    "oracle": Oracle,
}
MODEL_NAMES = tuple(MODELS)
LEARNT_MODELS = tuple(name for name, cls in MODELS.items() if cls is not Oracle)
"""The learnt models: the paper's five and PETS's probabilistic ensemble; the oracle (our upper bound) is not one."""


def model_class(name: str) -> type[DynamicsModel]:
    """The class registered as `name` (one of MODEL_NAMES)."""
    if name not in MODELS:
        raise ValueError(f"unknown model {name!r}; valid models: {', '.join(MODEL_NAMES)}")
    return MODELS[name]


__all__ = ["LEARNT_MODELS", "MODELS", "MODEL_NAMES", "DynamicsModel", "FitReport", "ModelDiverged", "Prediction",
           "model_class"]
