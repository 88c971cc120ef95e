"""Frozen configuration: the dataclasses of one run, their validation, `--set KEY=VALUE` parsing, and their JSON
form and hash. A leaf: it imports no registry (the profiles, which fill these from the models' and tasks' own
tables, are `profiles`)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import types
import typing
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping


PROFILES = ("paper", "quick")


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


def validate_model(cfg: ModelConfig) -> None:
    _check_positive(cfg, "members", "mc_samples", "gp_fit_iters")
    if any(w < 1 for w in cfg.hidden):
        raise ValueError(f"ModelConfig.hidden widths must be at least 1, got {cfg.hidden}")
    _check_choices(cfg, "model.")
    if not cfg.anchor_data_noise > 0:
        raise ValueError(f"ModelConfig.anchor_data_noise must be positive, got {cfg.anchor_data_noise}")
    _validate_train(cfg.train)


def validate_planner(cfg: PlannerConfig) -> None:
    _check_positive(cfg, "n_sequences", "horizon", "n_explore_candidates")
    _check_choices(cfg, "planner.")
    if not 0 <= cfg.epsilon <= 1:
        raise ValueError(f"PlannerConfig.epsilon must lie in [0, 1], got {cfg.epsilon}")
    if not 0 <= cfg.n_runners_up < cfg.n_sequences:
        raise ValueError(
            f"PlannerConfig.n_runners_up must lie in [0, n_sequences), got {cfg.n_runners_up} "
            f"with n_sequences = {cfg.n_sequences}"
        )


def default_of(key: str) -> Any:
    """The dataclass default of the setting `key` (a dotted path below RunConfig)."""
    cls: Any = RunConfig
    *parents, name = key.split(".")
    for part in parents:
        cls = typing.get_type_hints(cls)[part]
    (f,) = [f for f in fields(cls) if f.name == name]
    return f.default if f.default is not dataclasses.MISSING else f.default_factory()


def set_value(config: Any, key: str, value: Any) -> Any:
    """`config` with the setting `key` (dotted, `task_options.<name>` included) replaced by the typed `value`."""
    head, _, rest = key.partition(".")
    if head == "task_options":
        return replace(config, task_options={**config.task_options, rest: value})
    if rest:
        return replace(config, **{head: set_value(getattr(config, head), rest, value)})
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


def replace_path(obj: Any, parts: list[str], raw: str, key: str) -> Any:
    hints = typing.get_type_hints(type(obj))
    name, rest = parts[0], parts[1:]
    if dataclasses.is_dataclass(hints[name]):
        return replace(obj, **{name: replace_path(getattr(obj, name), rest, raw, key)})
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
def canonical_json(value: Any) -> str:
    """JSON with sorted keys and no whitespace: the same configuration always gives the same text."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=_json_default, allow_nan=True)


def hash_config(config: dict[str, Any]) -> str:
    """SHA-256 (hex) of a configuration's canonical JSON: a run's identity within its cell.

    `config_hash(c)` is this of `config_to_dict(c)`, so runs written by `run` and by `bench` recognise each other."""
    return hashlib.sha256(canonical_json(config).encode()).hexdigest()


def _json_default(value: Any) -> Any:
    import numpy as np  # here, not at the top: the command line imports this module while it parses

    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON-serialisable in a run configuration: {type(value).__name__}")

