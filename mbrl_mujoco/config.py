"""Frozen configuration: the paper's per-task tables, the two profiles, and `--set KEY=VALUE` overrides."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
import types
import typing
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

# The paper's Table 4: hidden layers of the NN-based models, per task, as (layers, width).
PAPER_HIDDEN: dict[str, dict[str, tuple[int, int]]] = {
    "pendulum": {"det_nn": (2, 32), "det_ensemble": (2, 32), "concrete_dropout": (2, 100), "anchored_ensemble": (2, 40)},
    "inverted_pendulum": {"det_nn": (2, 40), "det_ensemble": (2, 40), "concrete_dropout": (2, 100), "anchored_ensemble": (2, 40)},
    "inverted_double_pendulum": {"det_nn": (2, 100), "det_ensemble": (2, 100), "concrete_dropout": (2, 200), "anchored_ensemble": (2, 100)},
    "reacher": {"det_nn": (2, 200), "det_ensemble": (2, 200), "concrete_dropout": (2, 500), "anchored_ensemble": (2, 200)},
    "hopper": {"det_nn": (3, 250), "det_ensemble": (3, 250), "concrete_dropout": (3, 1024), "anchored_ensemble": (2, 500)},
    "half_cheetah": {"det_nn": (3, 250), "det_ensemble": (3, 250), "concrete_dropout": (3, 1024), "anchored_ensemble": (2, 500)},
}

PAPER_HIDDEN_AS: dict[str, str] = {"prob_ensemble": "det_ensemble"}
"""NN models that the paper does not have, and the model of Table 4 whose widths each takes in the paper profile.
The probabilistic ensemble (PETS) is not in the paper, and its authors' code has none either (their option
`probabilistic_ensemble` builds the anchored ensemble, models/PNN.py), so no width of theirs exists: it takes the
deterministic ensemble's, the same networks with a variance head, so that the two differ only in the loss."""

PROFILES = ("paper", "quick")
NN_MODELS = (*next(iter(PAPER_HIDDEN.values())), *PAPER_HIDDEN_AS)
"""The NN-based models: the rows of Table 4, then those that borrow a row's widths."""
PROFILED_MODELS = (*NN_MODELS, "gp", "oracle")
"""The models the profiles size (widths, members, MC passes, the GP's mode, epochs): the built-in ones. Any other
model, a plugin, gets `ModelConfig`'s defaults under every profile; it reads only the fields it names in `settings`."""


def paper_hidden(env: str, model: str) -> tuple[int, ...]:
    """The hidden widths of `model` on `env` in the paper profile (Table 4, or the row it borrows); () for a model
    without hidden layers."""
    if env not in PAPER_HIDDEN:  # a plugin task: its own width for every NN model
        from mbrl_mujoco.tasks import task_class

        layers, width = task_class(env).model_width if model in NN_MODELS else (0, 0)
    else:
        layers, width = PAPER_HIDDEN[env].get(PAPER_HIDDEN_AS.get(model, model), (0, 0))
    return (width,) * layers


@dataclass(frozen=True)
class TrainConfig:
    """How a learnt model is fitted after every episode (DESIGN §2)."""

    lr: float = 1e-3
    batch_size: int = 32
    max_epochs: int = 30
    val_fraction: float = 0.1
    patience: int = 10
    # Each default below is our own earlier reading (the `ours` bundle); the profiles set the authors' choice.
    val_split: str = "random"
    """Validation rows: 'newest' (Keras' validation_split: the last rows as passed, the buffer's newest, as the
    authors' code) or 'random' (a fresh random 10 % per seed and fit, ours)."""
    keep_optimizer: bool = False
    """Keep Adam's moments and step count from one fit to the next (the authors' Keras model, compiled once), or
    start a fresh optimiser per fit (ours)."""
    restore_best: str = "always"
    """'early_stop' (Keras 2.3.1: the best weights are restored only when early stopping fires, the authors' code)
    or 'always' (also when the epoch budget ends first, ours)."""
    member_order: str = "shared"
    """Ensemble minibatch order: 'own' (each member its own shuffles, as separate Keras fits, the authors' code)
    or 'shared' (one order per seed for all its members, ours)."""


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
    # Each default below is our own earlier reading (the `ours` bundle); the profiles set the authors' choice.
    gp_kernel: str = "per_output"
    """'shared' (one Matérn-5/2 kernel for all output dimensions, lengthscales per input dimension: GPflow's GPR
    on multi-output Y, the authors' code) or 'per_output' (one kernel per output dimension, ours)."""
    gp_normalize: str = "max_abs"
    """The faithful GP's data normalisation: 'mean_std' (one scalar mean and std over the whole input matrix, and
    likewise for the targets, the authors' code) or 'max_abs' (each divided by its largest |value|, ours)."""
    init: str = "glorot_uniform"
    """Initial weights of the deterministic NN and ensemble: 'he_normal' (Keras' truncated normal, the authors'
    code) or 'glorot_uniform' (Keras' Dense default, ours)."""
    loss_reduction: str = "sum"
    """The MSE over output dimensions: 'mean' (Keras' mean_squared_error, the authors' code) or 'sum' (ours)."""
    regularizer_n: str = "rows"
    """N in the anchored and concrete-dropout regularisers: 'capacity' (the replay buffer's capacity, 2000, as the
    authors' code) or 'rows' (the rows of the fit, ours)."""
    anchor_lambda: str = "plain"
    """Anchored ensembling's λ_l: 'per_output' (data_noise / (out_dim · σ²_l), the authors' code) or 'plain'
    (data_noise / σ²_l, Pearce et al.'s formula, ours)."""
    anchor_init: str = "anchor"
    """Anchored ensembling's initial weights: 'separate' (a second draw from the prior, the authors' code) or
    'anchor' (start at the anchor, ours)."""
    output_bias: bool = True
    """Whether the MLP's output layer has a bias (the authors' anchored ensemble has none)."""
    dropout_masks: str = "per_pass"
    """Concrete dropout's masks at prediction: 'per_row' (each query its own, as Keras draws them, the authors'
    code) or 'per_pass' (one set per MC pass shared by all queries, ours)."""
    pe_propagation: str = "mean"
    """How the probabilistic ensemble plans: 'mean' (the ensemble mean fed back, as every model) or 'ts_inf'
    (PETS's TS-∞: each sequence follows one member, drawn per sequence, for the whole horizon, on its mean)."""
    train: TrainConfig = field(default_factory=TrainConfig)


@dataclass(frozen=True)
class PlannerConfig:
    """The planner and exploration (DESIGN §2). `name` picks the planner (`planning.planner_class`: random shooting,
    the paper's, or CEM, or a plugin); N sequences of H steps per plan, whatever the planner does with them, so
    that planners compare at equal model calls. The `cem_*` fields are CEM's (planning/cem.py, PETS's defaults)."""

    n_sequences: int = 500
    horizon: int = 20
    epsilon: float = 0.01
    n_explore_candidates: int = 50
    n_runners_up: int = 3
    name: str = "random_shooting"
    cem_iterations: int = 5
    cem_elite_fraction: float = 0.1
    cem_alpha: float = 0.1
    cem_plan: str = "mean"
    cem_warm_start: bool = True


DTYPES = ("float32", "float64")
MAX_SEED = 2**62
"""Seeds lie below this: SQLite stores 64-bit signed integers, and the seeds' random streams take 62-bit draws."""
DEVICES = ("auto", "cpu", "cuda")


@dataclass(frozen=True)
class RunConfig:
    """Everything one cell (task × model × seeds) needs, fully resolved: the run is a function of this alone."""

    env: str
    """Task name (one of mbrl_mujoco.tasks.TASK_NAMES)."""
    model: ModelConfig
    profile: str
    """The profile it was resolved from ('paper' or 'quick'); overrides may have changed it since."""
    seeds: tuple[int, ...]
    episodes: int
    """Episodes per seed, the first one random."""
    backend: str = "mujoco"
    buffer_size: int = 2000
    """Replay buffer capacity: the last `buffer_size` transitions of each seed."""
    device: str = "cpu"
    """'cpu' or 'cuda' (resolved from 'auto')."""
    dtype: str = "float32"
    """Model and planner precision; 'float64' for the exactness tests."""
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    task_options: dict[str, Any] = field(default_factory=dict, hash=False)
    """Keyword options of the task's constructor, e.g. {'height_mode': 'relative'} for the hopper."""
    eval_horizon: int = 20
    """Open-loop horizon of the per-episode multi-step prediction error."""
    episode_steps: int | None = None
    """Control steps per episode; None is the task's horizon (the paper's Table 2). Episodes never end early."""

    def __post_init__(self):
        if self.episodes < 1:
            raise ValueError(f"episodes must be at least 1, got {self.episodes}")
        if not self.seeds:
            raise ValueError("seeds must be a non-empty list of integers")
        if any(not isinstance(s, int) or s < 0 for s in self.seeds):
            raise ValueError(f"seeds must be non-negative integers, got {self.seeds}")
        if max(self.seeds) >= MAX_SEED:
            raise ValueError(f"seeds must be below 2**62 (a store keeps them as SQLite integers), got {max(self.seeds)}")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct, got {self.seeds}")
        if self.buffer_size < 2:
            raise ValueError(f"buffer_size must be at least 2 (the models fit on one transition and validate on "
                             f"another), got {self.buffer_size}")
        if self.dtype not in DTYPES:
            raise ValueError(f"unknown dtype {self.dtype!r}; valid dtypes: {', '.join(DTYPES)}")
        if self.device not in ("cpu", "cuda"):
            raise ValueError(f"device must be resolved to 'cpu' or 'cuda', got {self.device!r}")
        if self.eval_horizon < 1:
            raise ValueError(f"eval_horizon must be at least 1, got {self.eval_horizon}")
        if self.episode_steps is not None and self.episode_steps < 2:
            raise ValueError(f"episode_steps must be at least 2 (the random first episode must give the models two "
                             f"transitions), or none for the task's horizon; got {self.episode_steps}")

    @property
    def torch_dtype(self):
        import torch

        return getattr(torch, self.dtype)


def _check_positive(obj: Any, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if value < 1:
            raise ValueError(f"{type(obj).__name__}.{name} must be at least 1, got {value}")


CHOICES: dict[str, tuple[str, ...]] = {
    "model.train.val_split": ("newest", "random"),
    "model.train.restore_best": ("early_stop", "always"),
    "model.train.member_order": ("own", "shared"),
    "model.gp_mode": ("faithful", "fitted"),
    "model.gp_kernel": ("shared", "per_output"),
    "model.gp_normalize": ("mean_std", "max_abs"),
    "model.init": ("he_normal", "glorot_uniform"),
    "model.loss_reduction": ("mean", "sum"),
    "model.regularizer_n": ("capacity", "rows"),
    "model.anchor_lambda": ("per_output", "plain"),
    "model.anchor_init": ("separate", "anchor"),
    "model.dropout_masks": ("per_row", "per_pass"),
    "model.pe_propagation": ("mean", "ts_inf"),
    "planner.cem_plan": ("mean", "best"),
}
"""The string options and their values, the authors' first."""


def _check_choices(obj: Any, prefix: str) -> None:
    for f in fields(obj):
        key = prefix + f.name
        if key in CHOICES and getattr(obj, f.name) not in CHOICES[key]:
            raise ValueError(f"unknown {key} {getattr(obj, f.name)!r}; valid values: {', '.join(CHOICES[key])}")


def _validate_train(cfg: TrainConfig) -> None:
    _check_positive(cfg, "batch_size", "max_epochs", "patience")
    _check_choices(cfg, "model.train.")
    if not (cfg.lr > 0 and math.isfinite(cfg.lr)):
        raise ValueError(f"TrainConfig.lr must be a positive number, got {cfg.lr}")
    if not 0 <= cfg.val_fraction < 1:
        raise ValueError(f"TrainConfig.val_fraction must lie in [0, 1), got {cfg.val_fraction}")


GP_MODES = CHOICES["model.gp_mode"]


def _validate_model(cfg: ModelConfig) -> None:
    _check_positive(cfg, "members", "mc_samples", "gp_fit_iters")
    if any(w < 1 for w in cfg.hidden):
        raise ValueError(f"ModelConfig.hidden widths must be at least 1, got {cfg.hidden}")
    if cfg.name in NN_MODELS and not cfg.hidden:
        raise ValueError(f"model.hidden of {cfg.name} must list at least one layer width, e.g. 64,64; got none")
    _check_choices(cfg, "model.")
    if not cfg.anchor_data_noise > 0:
        raise ValueError(f"ModelConfig.anchor_data_noise must be positive, got {cfg.anchor_data_noise}")
    _validate_train(cfg.train)


def _validate_planner(cfg: PlannerConfig) -> None:
    _check_positive(cfg, "n_sequences", "horizon", "n_explore_candidates")
    _check_choices(cfg, "planner.")
    if not 0 <= cfg.epsilon <= 1:
        raise ValueError(f"PlannerConfig.epsilon must lie in [0, 1], got {cfg.epsilon}")
    if not 0 <= cfg.n_runners_up < cfg.n_sequences:
        raise ValueError(
            f"PlannerConfig.n_runners_up must lie in [0, n_sequences), got {cfg.n_runners_up} "
            f"with n_sequences = {cfg.n_sequences}"
        )


# ---------------------------------------------------------------------------------------------------------------
# Profiles

ENSEMBLE_MEMBERS = {"det_ensemble": 5, "anchored_ensemble": 5, "prob_ensemble": 5}
"""E = 5 for the ensembles (paper §3.1; PETS's probabilistic ensemble has 5 members too)."""

# The quick profile, per task: (episodes, random-shooting sequences N, planning horizon H, steps per episode or None
# for the task's full horizon). Chosen by measurement so that one cell of 5 seeds takes about half a minute of one
# core for most models (see `quick_profile` and the notes in the README).
QUICK_PLAN: dict[str, tuple[int, int, int, int | None]] = {
    "pendulum": (5, 60, 15, None),
    "inverted_pendulum": (6, 60, 15, None),
    "inverted_double_pendulum": (6, 60, 15, None),
    "reacher": (8, 60, 10, None),
    "hopper": (4, 40, 10, 150),
    "half_cheetah": (4, 40, 10, 150),
}
QUICK_PLAN_OTHER = (5, 60, 15, None)
"""The quick plan of a task from outside the package (a plugin): the pendulum's."""
QUICK_WIDTH = 64
"""Hidden width of every NN-based model in the quick profile (two layers)."""
QUICK_MC_SAMPLES = 5
QUICK_MAX_EPOCHS = 15
QUICK_MEMBERS = 3


def paper_profile(env: str, model: str, task_episodes: int) -> tuple[ModelConfig, PlannerConfig, int, int | None]:
    """DESIGN §2 exactly: Table 4 widths, E = 5, T = 20, N = 500, H = 20, ε = 0.01, 50 IG candidates, Table 2
    episodes, the faithful (unfitted) GP, no standardisation; a plugin model gets ModelConfig's defaults."""
    model_cfg = ModelConfig(
        name=model,
        hidden=paper_hidden(env, model),
        members=ENSEMBLE_MEMBERS.get(model, 1),
        mc_samples=20,
        gp_mode="faithful",
    ) if model in PROFILED_MODELS else ModelConfig(name=model)
    return model_cfg, PlannerConfig(), task_episodes, None


def quick_profile(env: str, model: str, task_episodes: int) -> tuple[ModelConfig, PlannerConfig, int, int | None]:
    """The paper's algorithm scaled down for a 2-core laptop. Relative to `paper_profile` it changes only sizes:

    - episodes per task from Table 2 to QUICK_PLAN (4 to 8, the first still random);
    - random shooting N = 500 → 60 sequences (40 on hopper and half_cheetah), horizon H = 20 → 10 to 15;
    - hopper and half_cheetah episodes of 150 control steps instead of 500 (the other tasks keep their horizon);
    - NN widths from Table 4 to two layers of QUICK_WIDTH = 64 for every NN model;
    - ensembles E = 5 → 3 members, concrete dropout T = 20 → 5 MC passes;
    - training up to 30 → 15 epochs per episode (patience, batch, lr, validation split unchanged).

    ε, the 50 IG candidates, the 2000-transition buffer, delta targets, the faithful GP and the procedure itself
    are unchanged. A plugin model gets ModelConfig's defaults (the planner's sizes and the episodes as above).
    """
    episodes, n_sequences, horizon, steps = QUICK_PLAN.get(env, QUICK_PLAN_OTHER)
    layers = 2 if model in NN_MODELS else 0
    model_cfg = ModelConfig(
        name=model,
        hidden=(QUICK_WIDTH,) * layers,
        members=QUICK_MEMBERS if model in ENSEMBLE_MEMBERS else 1,
        mc_samples=QUICK_MC_SAMPLES,
        gp_mode="faithful",
        train=TrainConfig(max_epochs=QUICK_MAX_EPOCHS),
    ) if model in PROFILED_MODELS else ModelConfig(name=model)
    planner = PlannerConfig(n_sequences=n_sequences, horizon=horizon)
    return model_cfg, planner, min(episodes, task_episodes), steps


_PROFILE_BUILDERS = {"paper": paper_profile, "quick": quick_profile}
assert tuple(_PROFILE_BUILDERS) == PROFILES


# ---------------------------------------------------------------------------------------------------------------
# The authors' code where the paper is silent, and our earlier readings as a named bundle beside it

_KERAS_TRAINING = {"model.train.val_split": "newest", "model.train.keep_optimizer": True,
                   "model.train.restore_best": "early_stop"}
"""How the authors' Keras models were fitted: `validation_split` (the newest rows), one compiled model per
network (Adam's state carries over), Keras 2.3.1's EarlyStopping (best weights only when it stops early)."""

AUTHORS_CHOICES: dict[str, dict[str, Any]] = {
    "det_nn": {**_KERAS_TRAINING, "model.init": "he_normal", "model.loss_reduction": "mean"},
    "det_ensemble": {**_KERAS_TRAINING, "model.train.member_order": "own", "model.init": "he_normal",
                     "model.loss_reduction": "mean"},
    "concrete_dropout": {**_KERAS_TRAINING, "model.regularizer_n": "capacity", "model.dropout_masks": "per_row"},
    "anchored_ensemble": {**_KERAS_TRAINING, "model.train.member_order": "own", "model.loss_reduction": "mean",
                          "model.anchor_lambda": "per_output", "model.anchor_init": "separate",
                          "model.output_bias": False, "model.regularizer_n": "capacity"},
    "gp": {"model.gp_kernel": "shared", "model.gp_normalize": "mean_std"},
    # Not the authors' model (PAPER_HIDDEN_AS): it takes their training procedure, the benchmark's, so that it is
    # fitted as the other ensembles are (each member its own order, as PETS's members too).
    "prob_ensemble": {**_KERAS_TRAINING, "model.train.member_order": "own"},
}
"""Per model, the settings (as `--set` keys) in which the authors' public code fixes what the paper leaves open
(AUTHORS_CODE.md gives each one's file). Both profiles take them: they are the algorithm, not its size. Each
key's dataclass default is our earlier reading."""

AUTHORS_TASK_OPTIONS: dict[str, dict[str, Any]] = {"pendulum": {"angle": "arccos"}}
"""Per task, the constructor options in which the authors' code fixes the reward (their `cost_functions.py`)."""


def paper_task_options(env: str) -> dict[str, Any]:
    """The task options both profiles run: the environment the paper ran (the task's `paper` variant, where one is
    built) and AUTHORS_TASK_OPTIONS."""
    from mbrl_mujoco.tasks import task_variants

    return {**({"variant": "paper"} if "paper" in task_variants(env) else {}), **AUTHORS_TASK_OPTIONS.get(env, {})}


VARIANTS = ("ours",)
"""Named bundles of settings, `--variant NAME`. `ours`: every one of the authors' choices above back to our
earlier reading (the dataclass or task-constructor default), on the gymnasium variants of the tasks, which
reproduces the results stored before the authors' choices and environments became the profiles' defaults."""


def variant_settings(variant: str, env: str, model: str) -> dict[str, Any]:
    """The settings (dotted keys → values) that `--variant variant` sets for the cell (env, model)."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; valid variants: {', '.join(VARIANTS)}")
    out = {key: _default_of(key) for key in AUTHORS_CHOICES.get(model, {})}
    defaults = _task_option_defaults(env)
    out.update({f"task_options.{name}": defaults[name] for name in paper_task_options(env)})
    return out


def _default_of(key: str) -> Any:
    """The dataclass default of the setting `key` (a dotted path below RunConfig)."""
    cls: Any = RunConfig
    *parents, name = key.split(".")
    for part in parents:
        cls = typing.get_type_hints(cls)[part]
    (f,) = [f for f in fields(cls) if f.name == name]
    return f.default if f.default is not dataclasses.MISSING else f.default_factory()


def _set_value(config: Any, key: str, value: Any) -> Any:
    """`config` with the setting `key` (dotted, `task_options.<name>` included) replaced by the typed `value`."""
    head, _, rest = key.partition(".")
    if head == "task_options":
        return replace(config, task_options={**config.task_options, rest: value})
    if rest:
        return replace(config, **{head: _set_value(getattr(config, head), rest, value)})
    return replace(config, **{head: value})


# ---------------------------------------------------------------------------------------------------------------
# Overrides: `--set KEY=VALUE` with dotted keys into the dataclasses

_FIXED_KEYS = {"env", "profile", "seeds", "device", "backend", "model.name"}
"""Fields that have their own command-line flags; `--set` refuses them so that a config has one source for each."""


def override_keys() -> list[str]:
    """Every key `--set` accepts (task options are `task_options.<constructor argument>`)."""

    def walk(cls: type, prefix: str) -> list[str]:
        keys = []
        hints = typing.get_type_hints(cls)
        for f in fields(cls):
            key = prefix + f.name
            if dataclasses.is_dataclass(hints[f.name]):
                keys += walk(hints[f.name], key + ".")
            elif key == "task_options":
                keys.append("task_options.<name>")
            elif key not in _FIXED_KEYS:
                keys.append(key)
        return keys

    return walk(RunConfig, "")


_TRUE, _FALSE = {"true", "1", "yes", "on"}, {"false", "0", "no", "off"}


def parse_value(key: str, raw: str, kind: Any) -> Any:
    """`raw` parsed as the type `kind` of the field `key`; ValueError naming the key and the expected type."""
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    try:
        if origin in (typing.Union, types.UnionType):
            if type(None) in args and raw.strip().lower() in ("none", "null"):
                return None
            (inner,) = [a for a in args if a is not type(None)]
            return parse_value(key, raw, inner)
        if origin is tuple:
            parts = [p for p in raw.replace(" ", "").split(",") if p]
            return tuple(parse_value(key, p, args[0]) for p in parts)
        if kind is bool:
            low = raw.strip().lower()
            if low not in _TRUE | _FALSE:
                raise ValueError
            return low in _TRUE
        if kind is int:
            return int(raw)
        if kind is float:
            value = float(raw)
            if not math.isfinite(value):
                raise ValueError
            return value
        if kind is str:
            if not raw:
                raise ValueError
            return raw
    except ValueError:
        pass
    else:
        raise TypeError(f"setting {key!r} has a type that --set cannot parse: {kind}")
    names = {int: "an integer", float: "a finite number", bool: "true or false", str: "a non-empty string"}
    plurals = {int: "integers", float: "numbers", str: "strings"}
    expected = f"comma-separated {plurals[args[0]]}, e.g. 64,64" if origin is tuple else names[kind]
    raise ValueError(f"bad value {raw!r} for setting {key!r}: expected {expected}")


def _replace_path(obj: Any, parts: list[str], raw: str, key: str) -> Any:
    hints = typing.get_type_hints(type(obj))
    name, rest = parts[0], parts[1:]
    if dataclasses.is_dataclass(hints[name]):
        return replace(obj, **{name: _replace_path(getattr(obj, name), rest, raw, key)})
    return replace(obj, **{name: parse_value(key, raw, hints[name])})


def parse_set(items: list[str] | tuple[str, ...]) -> dict[str, str]:
    """`['a.b=1', 'c=x']` → `{'a.b': '1', 'c': 'x'}`; ValueError on an item without '=' or with an empty key."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"malformed setting {item!r}: expected KEY=VALUE, e.g. planner.n_sequences=100")
        out[key.strip()] = value.strip()
    return out


def _task_parameters(env: str, variant: str) -> list:
    import inspect

    from mbrl_mujoco.tasks import task_class

    params = list(inspect.signature(task_class(env, variant).__init__).parameters.values())[1:]
    return [p for p in params if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


def _task_option_types(env: str, variant: str) -> dict[str, Any]:
    """The options of task `env` in `variant`, name → the type of its default (str where it has none): `variant`
    itself and the variant's constructor arguments."""
    types_ = {"variant": str}
    for p in _task_parameters(env, variant):
        types_[p.name] = type(p.default) if isinstance(p.default, (bool, int, float, str)) else str
    return types_


def _task_option_defaults(env: str, variant: str | None = None) -> dict[str, Any]:
    """The options of task `env` (in `variant`, default the default variant) that have defaults, name → default."""
    from mbrl_mujoco.tasks import DEFAULT_VARIANT

    variant = variant or DEFAULT_VARIANT
    return {"variant": DEFAULT_VARIANT, **{p.name: p.default for p in _task_parameters(env, variant)
                                           if p.default is not p.empty}}


def apply_overrides(config: RunConfig, overrides: Mapping[str, str]) -> RunConfig:
    """`config` with every `--set` key replaced by its parsed value (see `override_keys`)."""
    from mbrl_mujoco.tasks import DEFAULT_VARIANT

    valid = override_keys()
    # The task's variant first: the other task options are the variant's.
    for key, raw in sorted(overrides.items(), key=lambda item: item[0] != "task_options.variant"):
        parts = key.split(".")
        if parts[0] == "task_options" and len(parts) == 2:
            options = _task_option_types(config.env, config.task_options.get("variant", DEFAULT_VARIANT))
            if parts[1] not in options:
                raise ValueError(
                    f"unknown setting {key!r}: task {config.env!r} takes the options "
                    f"{', '.join(options) or '(none)'}"
                )
            value = parse_value(key, raw, options[parts[1]])
            config = replace(config, task_options={**config.task_options, parts[1]: value})
        elif key in valid:
            config = _replace_path(config, parts, raw, key)
        else:
            raise ValueError(f"unknown setting {key!r}; valid keys: {', '.join(valid)}")
    return config


def uses_setting(model: str, key: str) -> bool:
    """Whether the `--set` key `key` concerns `model`: every key but `model.<field>` ones, which concern the models
    whose class reads that field (`DynamicsModel.settings`)."""
    from mbrl_mujoco.models import model_class

    return not key.startswith("model.") or key.split(".")[1] in model_class(model).settings


PLANNER_SHARED = ("n_sequences", "horizon", "epsilon", "n_explore_candidates", "n_runners_up", "name")
"""The PlannerConfig fields every planner (and the exploration) reads; the others are one planner's `settings`."""


def _check_planner(config: RunConfig, overrides: Mapping[str, str]) -> None:
    """The planner exists, accepts its configuration, and reads every `planner.*` setting given."""
    from mbrl_mujoco.planning import planner_class

    cls = planner_class(config.planner.name)
    unused = [key for key in overrides if key.startswith("planner.")
              and key.split(".")[1] not in (*PLANNER_SHARED, *cls.settings)]
    if unused:
        raise ValueError(f"planner {config.planner.name} does not use the setting{'s' if len(unused) > 1 else ''} "
                         f"{', '.join(unused)}; its own settings: {', '.join(cls.settings) or 'none'}")
    cls.check_config(config.planner)


def resolve_device(device: str) -> str:
    """'auto' → 'cuda' when a GPU is visible, else 'cpu'; 'cuda' without a GPU is an error."""
    import torch

    if device not in DEVICES:
        raise ValueError(f"unknown device {device!r}; valid devices: {', '.join(DEVICES)}")
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' was asked for but torch sees no CUDA GPU; use --device cpu or auto")
    return device


def resolve_config(
    env: str,
    model: str,
    *,
    profile: str,
    seeds: tuple[int, ...] | list[int],
    episodes: int | None = None,
    device: str = "auto",
    backend: str = "mujoco",
    variant: str | None = None,
    overrides: Mapping[str, str] | None = None,
) -> RunConfig:
    """The fully resolved configuration of one cell: `profile`'s settings for (env, model) with the authors' choices
    (AUTHORS_CHOICES) on the paper's environments (`paper_task_options`), then `episodes`, then the named
    `variant`'s settings, then the `--set` overrides. Task options equal to the task's own default are dropped, so
    that a configuration has one form. Every invalid input raises ValueError naming what was wrong and what is
    allowed."""
    from mbrl_mujoco.models import model_class
    from mbrl_mujoco.sim import BACKENDS
    from mbrl_mujoco.tasks import get_task

    task = get_task(env)  # raises, listing the valid tasks
    model_class(model)  # raises, listing the valid models, or naming the plugin that cannot be loaded
    if profile not in _PROFILE_BUILDERS:
        raise ValueError(f"unknown profile {profile!r}; valid profiles: {', '.join(PROFILES)}")
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; valid backends: {', '.join(BACKENDS)}")
    if episodes is not None and episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
    model_cfg, planner_cfg, profile_episodes, episode_steps = _PROFILE_BUILDERS[profile](env, model, task.episodes)
    config = RunConfig(
        env=env,
        model=model_cfg,
        profile=profile,
        seeds=tuple(int(s) for s in seeds),
        episodes=episodes if episodes is not None else profile_episodes,
        backend=backend,
        device=resolve_device(device),
        planner=planner_cfg,
        episode_steps=episode_steps,
        task_options=paper_task_options(env),
    )
    for key, value in AUTHORS_CHOICES.get(model, {}).items():
        config = _set_value(config, key, value)
    for key, value in (variant_settings(variant, env, model) if variant else {}).items():
        config = _set_value(config, key, value)
    unused = [key for key in overrides or {} if not uses_setting(model, key)]
    if unused:
        used = ", ".join(f"model.{name}" for name in model_class(model).settings) or "none"
        raise ValueError(f"{model} does not use the setting{'s' if len(unused) > 1 else ''} {', '.join(unused)} "
                         f"(a variant of it would behave as the profile's own configuration); its settings: {used}")
    config = apply_overrides(config, overrides or {})
    defaults = _task_option_defaults(env, config.task_options.get("variant"))
    options = {k: v for k, v in config.task_options.items() if k not in defaults or defaults[k] != v}
    config = replace(config, task_options=options)
    _validate_model(config.model)
    _validate_planner(config.planner)
    _check_planner(config, overrides or {})
    if config.task_options:
        task = get_task(env, **config.task_options)  # the task validates its option values
    _check_memory(config, task.obs_dim, task.act_dim)
    return config


def memory_estimate(config: RunConfig, obs_dim: int, act_dim: int) -> dict[str, int]:
    """Bytes the largest tensors of a cell will take, by the setting that sizes each: the planner's sequences and
    their predicted states (S × N × H × (obs + act)), the network activations of one planning step (S × N ×
    members or MC passes × widest layer, a few alive at once), and the GP's kernel matrices and factors (S ×
    kernels × B² in float64, B = buffer_size). A lower bound of what the cell needs, good to a small factor."""
    s, n, h = len(config.seeds), config.planner.n_sequences, config.planner.horizon
    item = 8 if config.dtype == "float64" else 4
    model = config.model
    estimate = {"planner.n_sequences × planner.horizon": s * n * h * (obs_dim + act_dim) * item}
    if model.name in NN_MODELS:
        passes = model.mc_samples if model.name == "concrete_dropout" else model.members
        estimate["model.hidden × planner.n_sequences"] = 4 * s * n * passes * max(model.hidden) * item
    if model.name == "gp":
        kernels = 1 if model.gp_kernel == "shared" else obs_dim
        estimate["buffer_size"] = 3 * s * kernels * config.buffer_size ** 2 * 8
    return estimate


def _physical_memory() -> int | None:
    """This machine's RAM in bytes, None where the OS does not say."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def _check_memory(config: RunConfig, obs_dim: int, act_dim: int) -> None:
    """Refuse a configuration whose tensors alone would exceed this machine's memory, naming the setting, before
    anything is created (a store, a process) rather than failing (or swapping) hours into a grid."""
    ram = _physical_memory()
    estimate = memory_estimate(config, obs_dim, act_dim)
    key, need = max(estimate.items(), key=lambda item: item[1])
    if ram is not None and sum(estimate.values()) > ram:
        raise ValueError(f"{config.env}/{config.model.name} would need at least {sum(estimate.values()) / 2**30:.1f} "
                         f"GiB, more than this machine's {ram / 2**30:.1f} GiB; most of it ({need / 2**30:.1f} GiB) "
                         f"from {key}: lower it (or run fewer seeds at a time, --seeds)")


def config_to_dict(config: Any) -> dict[str, Any]:
    """A JSON-able dict of a (nested) config dataclass; tuples become lists."""

    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value):
            return {f.name: plain(getattr(value, f.name)) for f in fields(value)}
        if isinstance(value, Mapping):
            return {str(k): plain(v) for k, v in sorted(value.items())}
        if isinstance(value, (tuple, list)):
            return [plain(v) for v in value]
        return value

    return plain(config)


def config_from_dict(data: Mapping[str, Any]) -> RunConfig:
    """The inverse of `config_to_dict` for a RunConfig (configs travel as JSON, never pickled)."""
    model = dict(data["model"])
    model["hidden"] = tuple(model["hidden"])
    model["train"] = TrainConfig(**model["train"])
    return RunConfig(
        **{
            **data,
            "seeds": tuple(data["seeds"]),
            "model": ModelConfig(**model),
            "planner": PlannerConfig(**data["planner"]),
            "task_options": dict(data.get("task_options", {})),
        }
    )


def config_hash(config: RunConfig) -> str:
    """The run's identity within its cell: `hash_config` of its JSON form."""
    return hash_config(config_to_dict(config))


# ---------------------------------------------------------------------------------------------------------------
# Variants: what makes a run's configuration differ from its profile's, as a cell's identity and its row label

IDENTITY_EXEMPT = ("seeds", "device")
"""Settings that make no variant: the seeds that ran (a cell pools runs of disjoint seeds) and the device."""


def flat_settings(config: RunConfig) -> dict[str, Any]:
    """Every setting of `config` as dotted key → value, task options with the task's defaults filled in."""
    out: dict[str, Any] = {}

    def walk(obj: Any, prefix: str) -> None:
        for f in fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                walk(value, f"{prefix}{f.name}.")
            elif f.name != "task_options":
                out[prefix + f.name] = value

    walk(config, "")
    options = {**_task_option_defaults(config.env, config.task_options.get("variant")), **config.task_options}
    out.update({f"task_options.{name}": value for name, value in sorted(options.items())})
    return out


@functools.lru_cache(maxsize=None)
def _profile_settings(env: str, model: str, profile: str, backend: str) -> dict[str, Any]:
    return flat_settings(resolve_config(env, model, profile=profile, seeds=(0,), device="cpu", backend=backend))


def variant_of(config: RunConfig) -> dict[str, Any]:
    """The settings in which `config` differs from its profile's own configuration of its cell (seeds and device
    aside): the run's variant, empty for the profile's own. Runs of different variants are different rows."""
    base = _profile_settings(config.env, config.model.name, config.profile, config.backend)
    return {key: value for key, value in flat_settings(config).items()
            if key not in IDENTITY_EXEMPT and base.get(key) != value}


def variant_label(config: RunConfig) -> str:
    """The variant's name in tables and legends: '' for the profile's own configuration; else the name of each
    bundle (VARIANTS) whose settings it holds in full, then every other differing setting as key=value
    (`model.` and `task_options.` left off), joined by ' · '."""
    diff = variant_of(config)
    base = _profile_settings(config.env, config.model.name, config.profile, config.backend)
    parts = []
    for name in VARIANTS:
        bundle = {k: v for k, v in variant_settings(name, config.env, config.model.name).items() if base.get(k) != v}
        if bundle and all(k in diff and diff[k] == v for k, v in bundle.items()):
            parts.append(name)
            diff = {k: v for k, v in diff.items() if k not in bundle}
    for key, value in diff.items():
        short = key.removeprefix("model.").removeprefix("task_options.")
        parts.append(f"{short}={_setting_text(value)}")
    return " · ".join(parts)


def held_variants(config: RunConfig) -> tuple[str, ...]:
    """The bundles (VARIANTS) whose every setting `config` already has: a run whose configuration a bundle would
    leave unchanged is also that bundle's run (the oracle with `task_options.variant=gymnasium`, say, is the `ours`
    oracle, whatever else its label says)."""
    mine = flat_settings(config)
    return tuple(name for name in VARIANTS
                 if all(mine.get(k) == v for k, v in variant_settings(name, config.env, config.model.name).items()))


def _setting_text(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (tuple, list)):
        return ",".join(map(str, value))
    return str(value)


def canonical_json(value: Any) -> str:
    """JSON with sorted keys and no whitespace: the same configuration always gives the same text."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=_json_default, allow_nan=True)


def hash_config(config: dict[str, Any]) -> str:
    """SHA-256 (hex) of a configuration's canonical JSON: a run's identity within its cell.

    `config_hash(c)` is this of `config_to_dict(c)`, so runs written by `run` and by `bench` recognise each other."""
    return hashlib.sha256(canonical_json(config).encode()).hexdigest()


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON-serialisable in a run configuration: {type(value).__name__}")

