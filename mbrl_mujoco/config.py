"""Frozen configuration: the paper's per-task tables, the two profiles, and `--set KEY=VALUE` overrides."""

from __future__ import annotations

from dataclasses import dataclass, field

# The paper's Table 4: hidden layers of the NN-based models, per task, as (layers, width).
PAPER_HIDDEN: dict[str, dict[str, tuple[int, int]]] = {
    "pendulum": {"det_nn": (2, 32), "det_ensemble": (2, 32), "concrete_dropout": (2, 100), "anchored_ensemble": (2, 40)},
    "inverted_pendulum": {"det_nn": (2, 40), "det_ensemble": (2, 40), "concrete_dropout": (2, 100), "anchored_ensemble": (2, 40)},
    "inverted_double_pendulum": {"det_nn": (2, 100), "det_ensemble": (2, 100), "concrete_dropout": (2, 200), "anchored_ensemble": (2, 100)},
    "reacher": {"det_nn": (2, 200), "det_ensemble": (2, 200), "concrete_dropout": (2, 500), "anchored_ensemble": (2, 200)},
    "hopper": {"det_nn": (3, 250), "det_ensemble": (3, 250), "concrete_dropout": (3, 1024), "anchored_ensemble": (2, 500)},
    "half_cheetah": {"det_nn": (3, 250), "det_ensemble": (3, 250), "concrete_dropout": (3, 1024), "anchored_ensemble": (2, 500)},
}

PROFILES = ("paper", "quick")


@dataclass(frozen=True)
class TrainConfig:
    """How a learnt model is fitted after every episode (DESIGN §2)."""

    lr: float = 1e-3
    batch_size: int = 32
    max_epochs: int = 30
    val_fraction: float = 0.1
    patience: int = 10


@dataclass(frozen=True)
class ModelConfig:
    """One model's settings; fields a model does not use are ignored by it."""

    name: str
    hidden: tuple[int, ...] = ()
    """Hidden layer widths of the NN-based models, e.g. (250, 250, 250)."""
    members: int = 1
    """Ensemble members E (5 for the ensembles)."""
    mc_samples: int = 20
    """Concrete dropout's T stochastic passes at prediction."""
    standardize: bool = False
    """Per-dimension input and target standardisation (off in the paper profile)."""
    anchor_data_noise: float = 1e-3
    """Anchored ensembling's data-noise variance."""
    gp_mode: str = "faithful"
    """GP setting: 'faithful' (fixed random lengthscales, as the authors' code) or 'fitted' (type-II ML)."""
    gp_fit_iters: int = 50
    """Marginal-likelihood optimiser steps per episode for the fitted GP."""
    train: TrainConfig = field(default_factory=TrainConfig)


@dataclass(frozen=True)
class PlannerConfig:
    """Random shooting and exploration (DESIGN §2)."""

    n_sequences: int = 500
    horizon: int = 20
    epsilon: float = 0.01
    n_explore_candidates: int = 50
    n_runners_up: int = 3
