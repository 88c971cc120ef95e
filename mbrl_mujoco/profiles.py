"""The two profiles, the authors' choices and the named variants, and the resolution of one cell's configuration
from them: where the configuration dataclasses (`config`, which imports no registry) meet the registries of
models, tasks, planners and backends."""

from __future__ import annotations

import dataclasses
import functools
import inspect
import os
from dataclasses import fields, replace
from typing import Any, Mapping

from mbrl_mujoco.config import (
    IDENTITY_EXEMPT,
    PROFILES,
    ModelConfig,
    PlannerConfig,
    RunConfig,
    TrainConfig,
    default_of,
    override_keys,
    parse_value,
    replace_path,
    resolve_device,
    set_value,
    validate_model,
    validate_planner,
)
from mbrl_mujoco.models import MODEL_NAMES, MODELS, model_class
from mbrl_mujoco.models.mlp import NeuralModel, _Ensemble
from mbrl_mujoco.planning import planner_class
from mbrl_mujoco.names import BACKENDS, VARIANTS
from mbrl_mujoco.tasks import DEFAULT_VARIANT, Task, get_task, task_class, task_variants

NN_MODELS = tuple(name for name, cls in MODELS.items() if issubclass(cls, NeuralModel))
"""The built-in NN-based models (their class carries its column of the paper's Table 4, `paper_hidden`)."""
PROFILED_MODELS = MODEL_NAMES
"""The models the profiles size (widths, members, MC passes, the GP's mode, epochs): the built-in ones. Any other
model, a plugin, gets `ModelConfig`'s defaults with its class's own `profile_defaults` (`own_defaults`); it reads
only the fields it names in `settings`."""


def paper_hidden(env: str, model: str) -> tuple[int, ...]:
    """The hidden widths of `model` on `env` in the paper profile: the class's column of Table 4
    (`NeuralModel.paper_hidden`), or the task's own `model_width` for a task the column does not list; () for a
    model without hidden layers."""
    cls = model_class(model)
    if not issubclass(cls, NeuralModel):
        return ()
    layers, width = cls.paper_hidden.get(env) or task_class(env).model_width
    return (width,) * layers


# ---------------------------------------------------------------------------------------------------------------
# Profiles

ENSEMBLE_MEMBERS = {"det_ensemble": 5, "anchored_ensemble": 5, "prob_ensemble": 5}
"""E = 5 for the ensembles (paper §3.1; PETS's probabilistic ensemble has 5 members too)."""

# The quick profile, per task: (episodes, random-shooting sequences N, planning horizon H, steps per episode or None
# for the task's full horizon). Chosen by measurement so that one cell of 5 seeds takes about half a minute of one
# core for most models (see `quick_profile` and the procedure, docs/procedure.md).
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
    episodes, the faithful (unfitted) GP, no standardisation; a plugin model its own (`own_defaults`)."""
    model_cfg = ModelConfig(
        name=model,
        hidden=paper_hidden(env, model),
        members=ENSEMBLE_MEMBERS.get(model, 1),
        mc_samples=20,
        gp_mode="faithful",
    ) if model in PROFILED_MODELS else own_defaults(model, "paper", env)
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
    are unchanged. A plugin model gets its own (`own_defaults`), with the planner's sizes and the episodes as above.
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
    ) if model in PROFILED_MODELS else own_defaults(model, "quick", env)
    planner = PlannerConfig(n_sequences=n_sequences, horizon=horizon)
    return model_cfg, planner, min(episodes, task_episodes), steps


def own_defaults(model: str, profile: str, env: str) -> ModelConfig:
    """The configuration of a plugin model under `profile` on `env`: ModelConfig's defaults with the class's own
    `profile_defaults`; ValueError naming a field that ModelConfig lacks or the class does not read."""
    cls = model_class(model)
    own = dict(cls.profile_defaults(profile, env))
    known = {f.name for f in fields(ModelConfig)} - {"name"}
    bad = [key for key in own if key not in known or key not in cls.settings]
    if bad:
        raise ValueError(f"{model}.profile_defaults({profile!r}, {env!r}) sets {', '.join(map(repr, bad))}, which "
                         f"{'are' if len(bad) > 1 else 'is'} not among its settings ({', '.join(cls.settings) or 'none'})")
    return ModelConfig(name=model, **own)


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
    # Not the authors' model (its widths are the deterministic ensemble's): it takes their training procedure, the benchmark's, so that it is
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
    return {**({"variant": "paper"} if "paper" in task_variants(env) else {}), **AUTHORS_TASK_OPTIONS.get(env, {})}


def variant_settings(variant: str, env: str, model: str) -> dict[str, Any]:
    """The settings (dotted keys → values) that `--variant variant` sets for the cell (env, model)."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; valid variants: {', '.join(VARIANTS)}")
    out = {key: default_of(key) for key in AUTHORS_CHOICES.get(model, {})}
    defaults = task_option_defaults(env)
    out.update({f"task_options.{name}": defaults[name] for name in paper_task_options(env)})
    return out


def _task_parameters(env: str, variant: str) -> list:
    params = list(inspect.signature(task_class(env, variant).__init__).parameters.values())[1:]
    return [p for p in params if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


def _task_option_types(env: str, variant: str) -> dict[str, Any]:
    """The options of task `env` in `variant`, name → the type of its default (str where it has none): `variant`
    itself and the variant's constructor arguments."""
    types_ = {"variant": str}
    for p in _task_parameters(env, variant):
        types_[p.name] = type(p.default) if isinstance(p.default, (bool, int, float, str)) else str
    return types_


def task_option_defaults(env: str, variant: str | None = None) -> dict[str, Any]:
    """The options of task `env` (in `variant`, default the default variant) that have defaults, name → default."""
    variant = variant or DEFAULT_VARIANT
    return {"variant": DEFAULT_VARIANT, **{p.name: p.default for p in _task_parameters(env, variant)
                                           if p.default is not p.empty}}


def apply_overrides(config: RunConfig, overrides: Mapping[str, str]) -> RunConfig:
    """`config` with every `--set` key replaced by its parsed value (see `override_keys`)."""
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
            config = replace_path(config, parts, raw, key)
        else:
            raise ValueError(f"unknown setting {key!r}; valid keys: {', '.join(valid)}")
    return config


def uses_setting(model: str, key: str) -> bool:
    """Whether the `--set` key `key` concerns `model`: every key but `model.<field>` ones, which concern the models
    whose class reads that field (`DynamicsModel.settings`)."""
    return not key.startswith("model.") or key.split(".")[1] in model_class(model).settings


PLANNER_SHARED = ("n_sequences", "horizon", "epsilon", "n_explore_candidates", "n_runners_up", "name")
"""The PlannerConfig fields every planner (and the exploration) reads; the others are one planner's `settings`."""


def _check_planner(config: RunConfig, overrides: Mapping[str, str]) -> None:
    """The planner exists, accepts its configuration, and reads every `planner.*` setting given."""
    cls = planner_class(config.planner.name)
    unused = [key for key in overrides if key.startswith("planner.")
              and key.split(".")[1] not in (*PLANNER_SHARED, *cls.settings)]
    if unused:
        raise ValueError(f"planner {config.planner.name} does not use the setting{'s' if len(unused) > 1 else ''} "
                         f"{', '.join(unused)}; its own settings: {', '.join(cls.settings) or 'none'}")
    cls.check_config(config.planner)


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
        config = set_value(config, key, value)
    for key, value in (variant_settings(variant, env, model) if variant else {}).items():
        config = set_value(config, key, value)
    unused = [key for key in overrides or {} if not uses_setting(model, key)]
    if unused:
        used = ", ".join(f"model.{name}" for name in model_class(model).settings) or "none"
        raise ValueError(f"{model} does not use the setting{'s' if len(unused) > 1 else ''} {', '.join(unused)} "
                         f"(a variant of it would behave as the profile's own configuration); its settings: {used}")
    config = apply_overrides(config, overrides or {})
    defaults = task_option_defaults(env, config.task_options.get("variant"))
    options = {k: v for k, v in config.task_options.items() if k not in defaults or defaults[k] != v}
    config = replace(config, task_options=options)
    validate_model(config.model)
    if issubclass(model_class(model), NeuralModel) and not config.model.hidden:
        raise ValueError(f"model.hidden of {model} must list at least one layer width, e.g. 64,64; got none")
    validate_planner(config.planner)
    _check_planner(config, overrides or {})
    if config.task_options:
        task = get_task(env, **config.task_options)  # the task validates its option values
    _check_memory(config, task.obs_dim, task.act_dim)
    return config


def layer_widths(model: ModelConfig, obs_dim: int, act_dim: int) -> list[int]:
    """The widths of a neural model's layers, its input's to its output's: a mean per state dimension, and a
    log-variance beside it for the models that predict one (PETS's ensemble, concrete dropout)."""
    heads = 2 if model.name in ("prob_ensemble", "concrete_dropout") else 1
    return [obs_dim + act_dim, *model.hidden, heads * obs_dim]


def memory_estimate(config: RunConfig, obs_dim: int, act_dim: int) -> dict[str, int]:
    """Bytes the largest tensors of a cell will take, by the setting that sizes each:
    - the planner's sequences and their predicted states (S × N × H × (obs + act));
    - the network activations of one planning step (S × N × members or MC passes × widest layer, a few alive at
      once);
    - the exploration candidates with their predictions and activations (S × C × (obs + act + passes × widest));
    - the replay buffer (S × B × (2·obs + act) in float64, B = buffer_size), and the GP's kernel matrices and
      factors (S × kernels × B² in float64);
    - the networks' parameters, with their gradients, Adam's two moments and the best weights training keeps
      (five copies; six with the anchored ensemble's anchors).
    A lower bound of what the cell needs, good to a small factor."""
    s, n, h = len(config.seeds), config.planner.n_sequences, config.planner.horizon
    item = 8 if config.dtype == "float64" else 4
    model = config.model
    estimate = {"planner.n_sequences × planner.horizon": s * n * h * (obs_dim + act_dim) * item}
    candidates = s * config.planner.n_explore_candidates * (obs_dim + act_dim) * item
    buffer = s * config.buffer_size * (2 * obs_dim + act_dim) * 8
    if model.name in NN_MODELS:
        cls = model_class(model.name)
        passes = cls.passes(model)
        estimate["model.hidden × planner.n_sequences"] = 4 * s * n * passes * max(model.hidden) * item
        candidates += 4 * s * config.planner.n_explore_candidates * passes * max(model.hidden) * item
        widths = layer_widths(model, obs_dim, act_dim)
        members = model.members if issubclass(cls, _Ensemble) else 1
        parameters = s * members * sum(a * b + b for a, b in zip(widths, widths[1:]))
        copies = 6 if model.name == "anchored_ensemble" else 5
        estimate["model.hidden"] = copies * parameters * item
    if model.name == "gp":
        kernels = 1 if model.gp_kernel == "shared" else obs_dim
        buffer += 3 * s * kernels * config.buffer_size ** 2 * 8
    estimate["planner.n_explore_candidates"] = candidates
    estimate["buffer_size"] = buffer
    return estimate


# What a unit of each cell's work costs on one core, fitted to the finished cells of the committed stores
# (`runs.time_planning` and `time_training` apart, in relative error; `python -m benchmarks.cost_estimate` refits
# them) on the development machine (2 cores; a 512² float32 product at 55–135 GFLOP/s on one thread, depending on
# what shares it).
FLOP_S = 1.1e-11
"""Seconds per FLOP of a planning step's dense layers (about 90 GFLOP/s)."""
UNIT_S = 1.4e-9
"""Seconds per hidden unit and row of a planning step's network beyond its products: the bias, the activation
and the other passes over each activation."""
MODEL_CALL_S = 1.2e-4
"""Seconds of fixed cost per model call of a planning step (the tensors, the reward, the sampling around it)."""
MASK_S = 9.2e-9
"""Seconds per random number of concrete dropout's masks drawn per row ('per_row'): the uniform draw from the
seed's generator and the passes that turn it into a relaxed mask."""
TRAIN_FLOP_S = 9.2e-11
"""Seconds per FLOP of training (forward and backward of minibatches of 32: about 11 GFLOP/s)."""
BATCH_S = 5e-4
"""Seconds of fixed cost per minibatch of training, every member's."""
GP_ENTRY_S = 5.2e-9
"""Seconds per kernel entry of the GP's planning: a query row against a buffer row, per kernel."""
SIM_STEP_S = 1.2e-6
"""Seconds per MuJoCo step and degree of freedom of the oracle's rollouts (times 1 + nv)."""
BULLET_STEP_S = 3.7e-6
"""The same on the pybullet backend (the walkers' world), fitted to its committed oracle cells: 3 times MuJoCo's
(benchmarks/walkers_world.py: 0.9 s (hopper) and 2.2 s (half-cheetah) of CPU a control step and seed, against 0.17
and 0.22 s on MuJoCo; per degree of freedom the two engines' costs differ by task)."""


def _buffer_rows(config: RunConfig, task: Task, start: int) -> tuple[list[int], int]:
    """The buffer's rows before each planned episode of `config` from `start` on, and the steps of an episode."""
    steps = config.episode_steps or task.horizon
    return [min(config.buffer_size, k * steps) for k in range(max(start, 1), config.episodes)], steps


def neural_flops(config: RunConfig, *, start: int = 0, task: Task | None = None) -> tuple[float, float]:
    """The dense layers' floating-point operations of a neural model's cell `config` (from episode `start` on): its
    planning's forward passes, every head's (an upper bound: the planner's mean-only calls skip concrete dropout's
    log-variance head, under 1 % of its products at the paper's sizes), and its training's at max_epochs (a forward,
    a backward and the weights' gradients: three forward passes a row and member). `task`: the config's, where the
    caller has built it already."""
    task = task or get_task(config.env, **config.task_options)
    model, s, n, h = config.model, len(config.seeds), config.planner.n_sequences, config.planner.horizon
    widths = layer_widths(model, task.obs_dim, task.act_dim)
    row_flops = 2 * sum(a * b for a, b in zip(widths, widths[1:]))
    rows, steps = _buffer_rows(config, task, start)
    planning = len(rows) * steps * h * s * n * model_class(model.name).passes(model) * row_flops
    return planning, sum(model.train.max_epochs * s * model.members * 3 * row_flops * b for b in rows)


def cost_estimate(config: RunConfig, *, start: int = 0) -> float:
    """Core-seconds the cell `config` will take on one core (0.6 to 3 times the time nearly every cell of the
    committed stores took): its planning (H model calls a step, times the planner's rounds, on every step of every
    episode but the first, random one) and its training (up to max_epochs over the buffer after every episode),
    from the constants above. With `start`, only the episodes from `start` on: a run that goes on from a
    checkpoint holding `start` episodes."""
    task = get_task(config.env, **config.task_options)
    model, s, n, h = config.model, len(config.seeds), config.planner.n_sequences, config.planner.horizon
    rows, steps = _buffer_rows(config, task, start)
    planned = len(rows) * steps
    fixed = planned * h * planner_class(config.planner.name).rounds(config.planner) * MODEL_CALL_S  # per model call
    cls = model_class(model.name)
    if issubclass(cls, NeuralModel):
        planning, training = neural_flops(config, start=start, task=task)
        beyond = sum(model.hidden) * UNIT_S + cls.draws_per_pass(model, task.obs_dim + task.act_dim) * MASK_S
        batches = sum(model.train.max_epochs * b / model.train.batch_size for b in rows)
        return (fixed + planning * FLOP_S + planned * h * s * n * cls.passes(model) * beyond
                + training * TRAIN_FLOP_S + batches * BATCH_S)
    if model.name == "gp":
        kernels = 1 if model.gp_kernel == "shared" else task.obs_dim
        return fixed + sum(steps * h * s * kernels * n * b * GP_ENTRY_S for b in rows)
    if model.name == "oracle":
        step = BULLET_STEP_S if config.backend == "pybullet" else SIM_STEP_S
        return fixed + planned * h * s * n * task.frame_skip * (1 + task.model.nv) * step
    return fixed  # a plugin model: its calls' fixed cost, all that is known of it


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
    options = {**task_option_defaults(config.env, config.task_options.get("variant")), **config.task_options}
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


VARIANT_FAMILIES = ("model", "training", "planner", "task", "run")
"""What a setting of a variant configures, the families of ablations besides the named bundles (VARIANTS): the
model (`model.*`), its training (`model.train.*`), the planner, the task's options, the run's own fields."""


def variant_family(label: str) -> str:
    """The family of ablations of the variant `label` (`variant_label`'s text): the named bundle it holds (`ours`),
    else what its settings configure (VARIANT_FAMILIES), several joined by ' + ' in the label's order; '' for the
    profile's own configuration. Two variants of one family change the same kind of choice, so their figures and
    tables sit together."""
    model_fields = {f.name for f in fields(ModelConfig)}
    run_fields = {f.name for f in fields(RunConfig)}

    def family(part: str) -> str:
        key = part.split("=", 1)[0]
        if "=" not in part:  # a bundle's name
            return key
        if key.startswith("planner."):
            return "planner"
        if key.startswith("train."):  # model.train.*, its `model.` left off by variant_label
            return "training"
        if key in model_fields:
            return "model"
        return "run" if key in run_fields else "task"  # variant_label leaves `task_options.` off too

    return " + ".join(dict.fromkeys(family(part) for part in label.split(" · ") if part))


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

