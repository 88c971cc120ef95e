"""The fast trust test: each model fitted as the loop fits it, on the transitions of a fixed reference run of the
task, and scored on a held-out run, without the MBRL loop's planning.

Data. The reference run is the loop itself with the oracle (random shooting through the true dynamics at the
profile's sizes, its first episode random as in every run), for enough episodes that the last buffer holds only
planned transitions; the held-out run is the same with seeds `HELD_OUT_OFFSET` higher. Both are made by the tool
from their seeds, the same on every call (and kept in `data_dir`, keyed by their configuration, when one is given).

Fitting. A model is fitted after each reference episode on the buffer as it was then, warm-starting, as in a run of
its own. It is scored at three points of that sequence, the data sets:
- random: after episode 0, on its random-action transitions alone;
- early: once the buffer first holds half its capacity;
- late: after the last episode, on a full buffer of planned transitions.

Scores, per seed (then their mean), on the held-out run's random first episode and its last, planned one:
`one_step_mse`, `horizon_mse` (open-loop at the planner's horizon), `nll` and `coverage_95`
(`loop.prediction_diagnostics`); and the planner's own criterion on `RANKING_STATES` states of the planned episode:
`ranking_rho`, Spearman's ρ between the returns the model predicts for N random action sequences (its imagined
states under the task's reward, as the planner scores them) and their true returns (the simulator's), and
`regret`, (best true − true of the model's pick) / (best true − mean true): 0 when it picks the best sequence, 1
when its pick is no better than a random one.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

HELD_OUT_OFFSET = 1000
"""The held-out run's seeds are the reference run's plus this."""
RANKING_STATES = 8
"""States of the held-out planned episode from which the planner's criterion is scored."""
DATA_SETS = ("random", "early", "late")
SCORES = ("one_step_mse", "horizon_mse", "nll", "coverage_95", "ranking_rho", "regret")
HIGHER_IS_BETTER = {"one_step_mse": False, "horizon_mse": False, "nll": False, "coverage_95": None,
                    "ranking_rho": True, "regret": False}
"""How each score ranks models (None: no order, calibration is best at 0.95)."""


@dataclass(frozen=True)
class Transitions:
    """A run's transitions per seed, in order: `obs, actions, next_obs (S × T × dim)`, `physics (S × T × nstate)` the
    simulator's state before each step (NaN at an episode's first step, which no score starts from), `episode (T,)`
    the episode each belongs to."""

    obs: np.ndarray
    actions: np.ndarray
    next_obs: np.ndarray
    physics: np.ndarray
    episode: np.ndarray

    def of_episode(self, e: int) -> tuple[np.ndarray, ...]:
        chosen = self.episode == e
        return self.obs[:, chosen], self.actions[:, chosen], self.next_obs[:, chosen], self.physics[:, chosen]


class _Collector:
    """A loop observer that keeps every step; the state before a step is the one after the step before it."""

    wants_steps = True

    def __init__(self):
        self.rows: list[tuple] = []

    def on_run_start(self, *args) -> None: ...

    def on_episode(self, event) -> None: ...

    def on_run_end(self, error) -> None: ...

    def on_step(self, event) -> None:
        before = self.rows[-1][5] if self.rows and event.step > 0 else np.full_like(event.physics, np.nan)
        self.rows.append((event.episode, event.obs, event.action, event.next_obs, before, event.physics))


def reference_config(env: str, *, profile: str, seeds: Sequence[int], device: str = "cpu", backend: str = "mujoco",
                     overrides: dict[str, str] | None = None):
    """The oracle's run of `env` that the data come from: enough episodes for a buffer of planned transitions.
    `overrides` (`--set`) apply where the oracle reads them (the buffer, the planner, the episode length)."""
    from mbrl_mujoco.profiles import resolve_config, uses_setting
    from mbrl_mujoco.tasks import get_task

    config = resolve_config(env, "oracle", profile=profile, seeds=tuple(seeds), device=device, backend=backend,
                            overrides={k: v for k, v in (overrides or {}).items() if uses_setting("oracle", k)})
    steps = config.episode_steps or get_task(env, **config.task_options).horizon
    return replace(config, episodes=math.ceil(config.buffer_size / steps) + 1)


def collect(config, data_dir: Path | None = None) -> Transitions:
    """The transitions of the run of `config` (`reference_config`), from `data_dir` when it holds them (an .npz
    of arrays only, read without pickle), else run now (and saved there when given)."""
    from mbrl_mujoco.config import config_hash
    from mbrl_mujoco.loop import run_cell

    path = None if data_dir is None else Path(data_dir) / f"{config.env}-{config_hash(config)[:16]}.npz"
    if path is not None and path.exists():
        with np.load(path, allow_pickle=False) as saved:
            return Transitions(**{k: saved[k] for k in Transitions.__dataclass_fields__})
    collector = _Collector()
    run_cell(config, [collector])
    rows = collector.rows
    data = Transitions(obs=np.stack([r[1] for r in rows], 1), actions=np.stack([r[2] for r in rows], 1),
                       next_obs=np.stack([r[3] for r in rows], 1), physics=np.stack([r[4] for r in rows], 1),
                       episode=np.array([r[0] for r in rows]))
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, **{k: getattr(data, k) for k in Transitions.__dataclass_fields__})
    return data


@dataclass
class ModelScores:
    """One model's scores: data set → score → `(S,)` per seed; `fit_s` seconds of fitting, `score_s` of scoring."""

    model: str
    scores: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    fit_s: float = 0.0
    score_s: float = 0.0

    def mean(self, data_set: str, score: str) -> float:
        values = self.scores[data_set][score]
        finite = values[np.isfinite(values)]
        return float(finite.mean()) if finite.size else math.nan


def score_model(model_name: str, env: str, reference: Transitions, held_out: Transitions, *, profile: str,
                seeds: Sequence[int], device: str = "cpu", backend: str = "mujoco",
                overrides: dict[str, str] | None = None) -> ModelScores:
    """Fit `model_name` along the reference run and score it at each data set (module docstring)."""
    from mbrl_mujoco.loop import ReplayBuffer, build_model
    from mbrl_mujoco.profiles import resolve_config, uses_setting
    from mbrl_mujoco.seeding import seed_streams
    from mbrl_mujoco.tasks import get_task

    config = resolve_config(env, model_name, profile=profile, seeds=tuple(seeds), device=device, backend=backend,
                            overrides={k: v for k, v in (overrides or {}).items() if uses_setting(model_name, k)})
    task = get_task(env, **config.task_options)
    dtype, dev = config.torch_dtype, torch.device(config.device)
    model = build_model(config, task, [s.model for s in seed_streams(config.seeds, dev)])
    buffer = ReplayBuffer(len(seeds), config.buffer_size, task.obs_dim, task.act_dim, device=dev)
    episodes = sorted(set(reference.episode.tolist()))
    early = next(e for e in episodes if (reference.episode <= e).sum() >= config.buffer_size // 2)
    marks: dict[int, list[str]] = {}  # one episode may be two data sets (a buffer half full after the first)
    for episode, name in zip((episodes[0], early, episodes[-1]), DATA_SETS):
        marks.setdefault(episode, []).append(name)
    result = ModelScores(model_name)
    for e in episodes:
        obs, actions, next_obs, _ = reference.of_episode(e)
        buffer.extend(*[torch.as_tensor(x, device=dev) for x in (obs, actions, next_obs)])
        tic = time.perf_counter()
        model.fit(*buffer.training_data(dtype))
        result.fit_s += time.perf_counter() - tic
        if e in marks:
            tic = time.perf_counter()
            with torch.no_grad():
                scores = _scores(model, task, config, held_out, dtype, dev)
            result.scores.update({name: scores for name in marks[e]})
            result.score_s += time.perf_counter() - tic
    return result


def _scores(model, task, config, held_out: Transitions, dtype, device) -> dict[str, np.ndarray]:
    from mbrl_mujoco.loop import prediction_diagnostics

    horizon = config.planner.horizon
    parts = []
    episodes = sorted(set(held_out.episode.tolist()))
    for e in (episodes[0], episodes[-1]):
        obs, actions, next_obs, _ = held_out.of_episode(e)
        tensors = [torch.as_tensor(x, device=device, dtype=dtype) for x in (obs, actions, next_obs)]
        parts.append(prediction_diagnostics(model, *tensors, horizon))
    out = {"one_step_mse": np.mean([p["one_step_mse"] for p in parts], axis=0),
           "horizon_mse": np.mean([p["open_loop_mse"] for p in parts], axis=0),
           "nll": np.mean([p["nll"] for p in parts], axis=0),
           "coverage_95": np.mean([p["coverage_95"] for p in parts], axis=0)}
    out.update(_ranking(model, task, config, held_out, episodes[-1], dtype, device))
    return out


def _ranking(model, task, config, held_out: Transitions, episode: int, dtype, device) -> dict[str, np.ndarray]:
    """ρ and regret of the model's scores of N random sequences against their true returns, from RANKING_STATES
    states spread over the episode (the same sequences for every model: drawn from a generator of the state's
    index and the seed)."""
    from mbrl_mujoco.loop import build_model
    from mbrl_mujoco.planning.base import score
    from mbrl_mujoco.profiles import resolve_config
    from mbrl_mujoco.trust import spearman

    obs, _, _, physics = held_out.of_episode(episode)
    s, t = obs.shape[:2]
    n, h = config.planner.n_sequences, config.planner.horizon
    oracle = resolve_config(config.env, "oracle", profile=config.profile, seeds=config.seeds, device="cpu",
                            backend=config.backend)
    truth = build_model(replace(oracle, task_options=config.task_options), task, [torch.Generator() for _ in range(s)])
    low = torch.as_tensor(task.act_low, dtype=torch.float64)
    high = torch.as_tensor(task.act_high, dtype=torch.float64)
    rho, regret = [], []
    for k, step in enumerate(np.linspace(1, t - 1, RANKING_STATES).round().astype(int)):  # step 0 has no state
        g = torch.Generator().manual_seed(10_000 + k)
        actions = low + (high - low) * torch.rand(s, n, h, task.act_dim, generator=g, dtype=torch.float64)
        start = torch.as_tensor(obs[:, step], dtype=torch.float64)
        truth.observe_state(physics[:, step])
        true = score(task, start, actions, truth.imagine(start, actions)).numpy()
        model.observe_state(physics[:, step])
        predicted = model.imagine(start.to(device, dtype), actions.to(device, dtype))
        guess = score(task, start.to(device, dtype), actions.to(device, dtype), predicted).to("cpu", torch.float64).numpy()
        rho.append(spearman(guess, true))
        pick = true[np.arange(s), guess.argmax(axis=1)]
        best, mean = true.max(axis=1), true.mean(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            regret.append((best - pick) / (best - mean))
    return {"ranking_rho": np.nanmean(rho, axis=0), "regret": np.nanmean(regret, axis=0)}


def run_trust_test(env: str, models: Sequence[str], *, profile: str, seeds: Sequence[int], device: str = "cpu",
                   backend: str = "mujoco", data_dir: Path | None = None, overrides: dict[str, str] | None = None
                   ) -> tuple[list[ModelScores], dict[str, float]]:
    """Every model's scores on the task, and the seconds spent collecting the data ('reference', 'held_out')."""
    timing = {}
    runs = {}
    for name, run_seeds in (("reference", seeds), ("held_out", [s + HELD_OUT_OFFSET for s in seeds])):
        tic = time.perf_counter()
        runs[name] = collect(reference_config(env, profile=profile, seeds=run_seeds, device=device, backend=backend,
                                              overrides=overrides), data_dir)
        timing[name] = time.perf_counter() - tic
    return [score_model(m, env, runs["reference"], runs["held_out"], profile=profile, seeds=seeds, device=device,
                        backend=backend, overrides=overrides) for m in models], timing
