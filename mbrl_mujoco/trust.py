"""How far a model's offline measurements tell its closed-loop return: rank correlations of the stored diagnostics
with the return, over cells and seeds.

A point is one seed of one cell (a task's model and variant): its mean return over all episodes (the paper's
statistic per seed) against its median diagnostic over the episodes where the diagnostic is defined (1 onward;
`CellSummary.seed_diagnostics`; the median, since open-loop errors are heavy-tailed). Each diagnostic is turned
into a score where higher should mean better (`SCORES`: minus an error or an NLL, minus the distance of the 95 %
coverage from 0.95), so that a positive correlation says the diagnostic ranks as the return does.

Per task: Spearman's ρ and Kendall's τ-b over the task's points, across model classes (every cell of the task) and
within each model class (its variants' points), each with a 95 % percentile interval from a bootstrap over the
points. Across tasks: the mean of the per-task coefficients, its interval from a bootstrap stratified by task (the
points resampled within each task), so that tasks of different return scales are never pooled into one ranking.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from scipy.stats import rankdata

from mbrl_mujoco.statistics import CellSummary

SCORES: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "one_step_mse": lambda v: -v,
    "open_loop_mse": lambda v: -v,
    "nll": lambda v: -v,
    "coverage_95": lambda v: -np.abs(v - 0.95),
}
"""Diagnostic → its score (higher should be better)."""
MIN_POINTS = 4
"""Fewer points than this give no coefficient."""
RESAMPLES = 1000
SEED = 0
ALL_MODELS = "all models"
"""The model key of the coefficients over every model class of a task."""
ALL_TASKS = "all tasks"
"""The task key of the coefficients averaged over tasks."""


@dataclass(frozen=True)
class Correlation:
    """Spearman's ρ and Kendall's τ-b of a score with the return over `n` points (`tasks` of them for the mean
    over tasks), each with its 95 % bootstrap interval; NaN where fewer than MIN_POINTS points (on a task) or no
    spread allow one."""

    n: int
    tasks: int
    spearman: float
    spearman_low: float
    spearman_high: float
    kendall: float
    kendall_low: float
    kendall_high: float


def points(cells: Sequence[CellSummary], diagnostic: str) -> tuple[np.ndarray, np.ndarray]:
    """(score, return) of every seed of `cells` where the diagnostic is defined, each `(P,)`."""
    scores, returns = [], []
    for cell in cells:
        values = cell.seed_diagnostics.get(diagnostic)
        if values is None:
            continue
        seed_returns = cell.returns.mean(axis=1)
        defined = np.isfinite(values)
        scores.append(SCORES[diagnostic](values[defined]))
        returns.append(seed_returns[defined])
    if not scores:
        return np.empty(0), np.empty(0)
    return np.concatenate(scores), np.concatenate(returns)


def spearman(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Spearman's ρ along the last axis of `x, y (… × n)` (average ranks for ties); NaN without spread."""
    rx, ry = rankdata(x, axis=-1), rankdata(y, axis=-1)
    rx = rx - rx.mean(axis=-1, keepdims=True)
    ry = ry - ry.mean(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (rx * ry).sum(-1) / np.sqrt((rx * rx).sum(-1) * (ry * ry).sum(-1))


def kendall(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Kendall's τ-b along the last axis of `x, y (… × n)`; NaN without spread. O(n²) per row, in blocks."""
    x, y = np.atleast_2d(x), np.atleast_2d(y)
    out = np.empty(x.shape[0])
    block = max(1, 2_000_000 // max(1, x.shape[1] ** 2))
    for start in range(0, x.shape[0], block):
        xs, ys = x[start:start + block], y[start:start + block]
        sx = np.sign(xs[:, :, None] - xs[:, None, :]).astype(np.int8)  # ±1, 0 for ties
        sy = np.sign(ys[:, :, None] - ys[:, None, :]).astype(np.int8)
        concordance = (sx * sy).sum((1, 2), dtype=np.int64)
        with np.errstate(invalid="ignore", divide="ignore"):
            out[start:start + block] = concordance / np.sqrt((sx != 0).sum((1, 2)) * (sy != 0).sum((1, 2)))
    return out


@dataclass(frozen=True)
class _Stratum:
    """One task's points: ρ and τ, and their values on `RESAMPLES` resamples of the points (`(R,)` each)."""

    n: int
    rho: float
    tau: float
    rho_samples: np.ndarray
    tau_samples: np.ndarray


def _stratum(x: np.ndarray, y: np.ndarray, rng: np.random.Generator, n_resamples: int) -> _Stratum:
    index = rng.integers(0, x.size, size=(n_resamples, x.size))
    return _Stratum(x.size, float(spearman(x, y)), float(kendall(x, y)[0]), spearman(x[index], y[index]),
                    kendall(x[index], y[index]))


def correlate(strata: Sequence[tuple[np.ndarray, np.ndarray]], *, n_resamples: int = RESAMPLES,
              seed: int = SEED) -> Correlation:
    """The mean over strata (tasks) of ρ and τ of each stratum's (score, return) points, with percentile intervals
    from resampling the points within each stratum; strata of fewer than MIN_POINTS points are left out."""
    rng = np.random.default_rng(seed)
    return _combine([_stratum(x, y, rng, n_resamples) if x.size >= MIN_POINTS else _Stratum(x.size, *(math.nan,) * 4)
                     for x, y in strata])


def _combine(strata: Sequence[_Stratum]) -> Correlation:
    n = sum(s.n for s in strata)
    strata = [s for s in strata if s.n >= MIN_POINTS]
    if not strata:
        return Correlation(n, 0, *(math.nan,) * 6)

    def summary(values: list[float], samples: list[np.ndarray]) -> tuple[float, float, float]:
        mean = float(np.mean(values))
        drawn = np.mean(samples, axis=0)
        drawn = drawn[np.isfinite(drawn)]  # a resample of one repeated point has no spread
        if math.isnan(mean) or not drawn.size:
            return mean, math.nan, math.nan
        low, high = np.percentile(drawn, [2.5, 97.5])
        return mean, float(low), float(high)

    return Correlation(n, len(strata), *summary([s.rho for s in strata], [s.rho_samples for s in strata]),
                       *summary([s.tau for s in strata], [s.tau_samples for s in strata]))


def diagnostics_against_return(cells: Sequence[CellSummary], *, reference: Sequence[str] = ("oracle",)
                               ) -> dict[str, dict[tuple[str, str], Correlation]]:
    """diagnostic → (model or ALL_MODELS, task or ALL_TASKS) → Correlation, for the diagnostics of SCORES that
    `cells` (one profile and backend) recorded; the `reference` models (the oracle, which learns nothing) are left
    out."""
    learnt = [c for c in cells if c.model not in reference]
    envs = list(dict.fromkeys(c.env for c in learnt))
    models = list(dict.fromkeys(c.model for c in learnt))
    out: dict[str, dict[tuple[str, str], Correlation]] = {}
    for diagnostic in SCORES:
        if not any(np.isfinite(c.seed_diagnostics.get(diagnostic, np.array([np.nan]))).any() for c in learnt):
            continue
        table: dict[tuple[str, str], Correlation] = {}
        for model in (ALL_MODELS, *models):
            chosen = [c for c in learnt if model in (ALL_MODELS, c.model)]
            rng = np.random.default_rng(SEED)  # afresh per row: a row's intervals do not depend on the others
            per_task = {}
            for env in envs:
                x, y = points([c for c in chosen if c.env == env], diagnostic)
                if x.size:
                    per_task[env] = (_stratum(x, y, rng, RESAMPLES) if x.size >= MIN_POINTS
                                     else _Stratum(x.size, *(math.nan,) * 4))
                    table[(model, env)] = _combine([per_task[env]])
            if sum(s.n >= MIN_POINTS for s in per_task.values()) > 1:
                table[(model, ALL_TASKS)] = _combine(list(per_task.values()))
        out[diagnostic] = table
    return out


def kendall_over_tasks(tasks: Sequence[tuple[np.ndarray, Sequence[np.ndarray]]], *, n_resamples: int = RESAMPLES,
                       seed: int = SEED) -> tuple[float, float, float]:
    """(mean, low, high): the mean over tasks of Kendall's τ-b between the models' ranking by a score and by their
    closed-loop return, and its 95 % percentile interval from resampling the seeds within each task.

    A task is `(scores (M × S), returns)`: M models' score on each of the trust test's S seeds (higher is better;
    NaN where a seed has none) and, per model, its closed-loop return per seed (`(S_m,)`). On a task τ is taken
    between the models' mean score over the seeds where it is defined and their mean return.

    What is resampled, and why. The tasks are not: they are the benchmark's (the four finished ones), not a sample
    from a population of tasks, and four of them would give a bootstrap only 35 distinct resamples, whose
    percentile interval is coarse and too narrow (the bootstrap's variance of a mean of n is (n − 1) / n of the
    usual estimate). The seeds are: the interval says how far the mean τ over these tasks would move were the trust
    test and the closed loop run again with other seeds, not how it would carry over to a new task (the per-task τ
    show that spread). Within a task the trust test's seeds are drawn once for all models, since seed k of every
    model is fitted and scored on the same reference and held-out transitions (the scores are paired); the closed
    loop's are drawn per model, each cell being a run of its own (and not every cell need have the same seeds);
    the two draws are independent, being different experiments. Resamples where τ is undefined (a model left with
    only undefined seeds, or no spread) are left out."""
    if not tasks:
        raise ValueError("no task to take Kendall's τ over")
    rng = np.random.default_rng(seed)
    point, drawn = [], []
    for scores, returns in tasks:
        scores = np.asarray(scores, dtype=float)
        scores = np.where(np.isfinite(scores), scores, math.nan)  # as ModelScores.mean: finite seeds only
        if scores.ndim != 2 or scores.shape[0] != len(returns) or scores.shape[0] < 2:
            raise ValueError(f"a task's scores must be (models × seeds) for 2 models or more, with one array of "
                             f"returns per model; got scores {scores.shape} and {len(returns)} return arrays")
        if not np.isfinite(scores).any(axis=1).all() or min(map(len, returns)) == 0:
            raise ValueError("every model of a task needs a score on one seed at least and a closed-loop return")
        point.append(kendall(np.nanmean(scores, axis=1), [np.mean(r) for r in returns])[0])
        index = rng.integers(0, scores.shape[1], size=(n_resamples, scores.shape[1]))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a resample of only undefined seeds: left out below
            score_means = np.nanmean(scores[:, index], axis=2).T  # R × M
        return_means = np.stack([np.asarray(r, dtype=float)[rng.integers(0, len(r), size=(n_resamples, len(r)))]
                                 .mean(axis=1) for r in returns], axis=1)
        undefined = ~np.isfinite(score_means).all(axis=1)
        tau = kendall(np.where(undefined[:, None], 0.0, score_means), return_means)
        drawn.append(np.where(undefined, math.nan, tau))
    mean = float(np.mean(point))
    samples = np.mean(drawn, axis=0)
    samples = samples[np.isfinite(samples)]
    if math.isnan(mean) or not samples.size:
        return mean, math.nan, math.nan
    low, high = np.percentile(samples, [2.5, 97.5])
    return mean, float(low), float(high)
