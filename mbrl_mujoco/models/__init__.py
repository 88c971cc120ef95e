"""Dynamics models behind one protocol, and their registry: built-in models, entry-point plugins and `module:Class`."""

from __future__ import annotations

from mbrl_mujoco import plugins
from mbrl_mujoco.models.base import DynamicsModel, FitReport, ModelDiverged, Prediction
from mbrl_mujoco.models.concrete_dropout import ConcreteDropoutNN
from mbrl_mujoco.models.gp import GaussianProcess
from mbrl_mujoco.models.mlp import AnchoredEnsemble, DeterministicEnsemble, DeterministicNN
from mbrl_mujoco.models.oracle import Oracle
from mbrl_mujoco.models.prob_ensemble import ProbabilisticEnsemble
from mbrl_mujoco.names import MODEL_ENTRY_POINTS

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
"""The built-in models, in the paper's order; `model_names()` adds the installed plugins."""
LEARNT_MODELS = tuple(name for name, cls in MODELS.items() if cls is not Oracle)
"""The learnt models: the paper's five and PETS's probabilistic ensemble; the oracle (our upper bound) is not one."""


ENTRY_POINTS = MODEL_ENTRY_POINTS
"""The entry-point group through which a package adds its own models (name = "module:Class")."""


def model_names() -> tuple[str, ...]:
    """Every registered model: the built-in ones (MODEL_NAMES), then the installed plugins (read now, not at import)."""
    return plugins.names(MODELS, ENTRY_POINTS)


def model_class(name: str) -> type[DynamicsModel]:
    """The class registered as `name` (built-in or installed plugin), or `module:Class` itself; ValueError naming the
    valid ones, or naming the plugin that cannot be loaded (a broken plugin costs only itself)."""
    return plugins.load(name, built_in=MODELS, group=ENTRY_POINTS, base=DynamicsModel, what="model")


def model_label(name: str) -> str:
    """The label a model's class gives itself (`DynamicsModel.label`); the name itself for a model not loadable here
    (a store written where a plugin was installed)."""
    try:
        return model_class(name).label
    except ValueError:
        return name


__all__ = ["ENTRY_POINTS", "LEARNT_MODELS", "MODELS", "MODEL_NAMES", "DynamicsModel", "FitReport", "ModelDiverged",
           "Prediction", "model_class", "model_label", "model_names"]
