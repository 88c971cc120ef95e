"""Dynamics models behind one protocol, and their registry."""

from __future__ import annotations

from importlib import import_module

from mbrl_mujoco.models.base import DynamicsModel, FitReport, ModelDiverged, Prediction

# name -> "module:Class"
_REGISTRY = {
    "det_nn": "mbrl_mujoco.models.mlp:DeterministicNN",
    "det_ensemble": "mbrl_mujoco.models.mlp:DeterministicEnsemble",
    "concrete_dropout": "mbrl_mujoco.models.concrete_dropout:ConcreteDropoutNN",
    "anchored_ensemble": "mbrl_mujoco.models.mlp:AnchoredEnsemble",
    "gp": "mbrl_mujoco.models.gp:GaussianProcess",
    "oracle": "mbrl_mujoco.models.oracle:Oracle",
}
MODEL_NAMES = tuple(_REGISTRY)
LEARNT_MODELS = MODEL_NAMES[:5]
"""The paper's five models; the oracle is our upper bound."""


def model_class(name: str) -> type[DynamicsModel]:
    """The class registered as `name` (one of MODEL_NAMES)."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown model {name!r}; valid models: {', '.join(MODEL_NAMES)}")
    module, cls = _REGISTRY[name].split(":")
    return getattr(import_module(module), cls)


__all__ = ["LEARNT_MODELS", "MODEL_NAMES", "DynamicsModel", "FitReport", "ModelDiverged", "Prediction", "model_class"]
