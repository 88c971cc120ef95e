"""Statistics across tasks, after Agarwal et al. 2021, "Deep RL at the Edge of the Statistical Precipice" (what the
`rliable` package implements), written with numpy and scipy.

Input is `mbrl_mujoco.statistics.summarize`'s list of CellSummary of one (profile, backend) group. Every function here
is pure: the same cells give the same numbers (the bootstrap draws from a fixed seed, afresh for every statistic, so
a row's interval does not depend on which other rows there are).

- Score of a seed on a task: its mean return over all the cell's episodes (the paper's statistic per seed),
  oracle-normalised, `(return − random) / (oracle − random)` with the cell's `random_return` and `oracle_return`.
  A cell without an oracle return, or whose oracle is not above the random policy, has no score and is left out
  (`GroupAggregate.left_out` says which and why). A cell whose oracle has fewer seeds than it still counts, and
  `GroupAggregate.short_oracles` names its task.
- Per row (model, variant), over the tasks of the group where it has scores: the interquartile mean (IQM,
  `scipy.stats.trim_mean(x, 0.25)` of all its pooled (task, seed) scores, as rliable) and the plain mean, each
  with a 95 % percentile interval from a stratified bootstrap (strata = tasks: seeds resampled with replacement
  within each task).
- Probability of improvement P(X > Y) of row X over row Y over the tasks both have scores on: the mean over those
  tasks of P(x > y) for a random seed of each (ties count ½: the Mann–Whitney U statistic over n·m), with a
  95 % interval from a stratified bootstrap resampling X's and Y's seeds independently within each task
  (rliable's `StratifiedIndependentBootstrap`).
- Reference rows (the oracle, whose score is about 1 by construction) are left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.stats import trim_mean

from mbrl_mujoco.statistics import CellSummary

Row = tuple[str, str]
"""(model, variant), as `CellSummary.row`."""

AGGREGATE_RESAMPLES = 2000
AGGREGATE_SEED = 0
CONFIDENCE = 0.95
TRIM = 0.25
"""The IQM trims this fraction of the scores at each end (the middle 50 % remain)."""
REFERENCE_MODELS = ("oracle",)


# -- scores --------------------------------------------------------------------------------------------------------


def seed_returns(cell: CellSummary) -> np.ndarray:
    """`(S,)`: each seed's mean return over all of the cell's episodes (`returns (S × E)` averaged over E)."""
    return np.asarray(cell.returns, dtype=float).mean(axis=1)


def normalisation_problem(cell: CellSummary) -> str | None:
    """Why the cell has no normalised score ('no oracle run', 'oracle not above random'), or None if it has one."""
    if not math.isfinite(cell.random_return):
        return "no random-policy return"
    if not math.isfinite(cell.oracle_return):
        return "no oracle run"
    if cell.oracle_return <= cell.random_return:
        return "oracle not above random"
    return None


def normalised_scores(cell: CellSummary) -> np.ndarray | None:
    """`(S,)`: the per-seed mean returns oracle-normalised, `(r − random) / (oracle − random)` (0 = the random
    policy, 1 = the oracle); None where `normalisation_problem` finds one."""
    if normalisation_problem(cell) is not None:
        return None
    return (seed_returns(cell) - cell.random_return) / (cell.oracle_return - cell.random_return)


# -- point estimates -----------------------------------------------------------------------------------------------


def iqm(scores: np.ndarray, axis: int | None = None) -> np.ndarray | float:
    """Interquartile mean: `scipy.stats.trim_mean(scores, 0.25)`, the mean of the middle 50 % (rliable's IQM).
    `axis=None` pools every entry (`(N,)` or `(S × T)` → scalar); `axis=-1` on `(R × N)` gives `(R,)`."""
    scores = np.asarray(scores, dtype=float)
    if axis is None:
        return float(trim_mean(scores.reshape(-1), TRIM))
    return trim_mean(scores, TRIM, axis=axis)


def mean(scores: np.ndarray, axis: int | None = None) -> np.ndarray | float:
    """The plain mean of the pooled scores (same shapes as `iqm`)."""
    scores = np.asarray(scores, dtype=float)
    if axis is None:
        return float(scores.reshape(-1).mean())
    return scores.mean(axis=axis)


def probability_of_improvement(x: Sequence[np.ndarray], y: Sequence[np.ndarray]) -> float:
    """P(X > Y): for tasks k = 1..K with X's scores `x[k] (n_k,)` and Y's `y[k] (m_k,)`, the mean over tasks of
    `P(x > y)` for a random seed of each, ties counting ½ (the Mann–Whitney U statistic over n_k·m_k)."""
    if len(x) != len(y) or not x:
        raise ValueError("probability_of_improvement needs the same tasks, at least one, for both rows")
    return float(np.mean([_pairwise(np.asarray(a, float)[None], np.asarray(b, float)[None])[0]
                          for a, b in zip(x, y)]))


def _pairwise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """`a (R × n)`, `b (R × m)` → `(R,)`: the fraction of the n·m pairs with a > b, ties ½."""
    diff = a[:, :, None] - b[:, None, :]
    return (diff > 0).mean(axis=(1, 2)) + 0.5 * (diff == 0).mean(axis=(1, 2))


# -- the stratified bootstrap ----------------------------------------------------------------------------------------


def stratified_resamples(strata: Sequence[np.ndarray], n_resamples: int, rng: np.random.Generator) -> np.ndarray:
    """`(R × N)`, N = Σ n_k: R resamples of the pooled scores, each drawing n_k scores with replacement from
    stratum k (`strata[k] (n_k,)`) alone; columns in stratum order (stratum k's draws in its own block)."""
    blocks = []
    for values in strata:
        values = np.asarray(values, dtype=float).reshape(-1)
        blocks.append(values[rng.integers(0, values.size, size=(n_resamples, values.size))])
    return np.concatenate(blocks, axis=1)


def percentile_interval(samples: np.ndarray, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The percentile interval of bootstrap statistics `samples (R,)`."""
    tail = (1 - confidence) / 2 * 100
    low, high = np.percentile(samples, [tail, 100 - tail])
    return float(low), float(high)


def stratified_interval(strata: Sequence[np.ndarray], statistic: Callable[..., np.ndarray], *,
                        n_resamples: int = AGGREGATE_RESAMPLES, seed: int = AGGREGATE_SEED,
                        confidence: float = CONFIDENCE) -> tuple[float, float]:
    """95 % percentile interval of `statistic(pooled (R × N), axis=-1) → (R,)` (`iqm`, `mean`) over stratified
    resamples of the strata (`stratified_resamples`), from `np.random.default_rng(seed)`."""
    rng = np.random.default_rng(seed)
    samples = statistic(stratified_resamples(strata, n_resamples, rng), axis=-1)
    return percentile_interval(np.asarray(samples), confidence)


def improvement_interval(x: Sequence[np.ndarray], y: Sequence[np.ndarray], *,
                         n_resamples: int = AGGREGATE_RESAMPLES, seed: int = AGGREGATE_SEED,
                         confidence: float = CONFIDENCE) -> tuple[float, float]:
    """95 % percentile interval of `probability_of_improvement(x, y)`: per resample, X's and Y's seeds are each
    resampled with replacement within every task, independently."""
    rng = np.random.default_rng(seed)
    per_task = []
    for a, b in zip(x, y):
        ra = stratified_resamples([a], n_resamples, rng)
        rb = stratified_resamples([b], n_resamples, rng)
        per_task.append(_pairwise(ra, rb))
    return percentile_interval(np.mean(per_task, axis=0), confidence)


# -- one (profile, backend) group ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class RowAggregate:
    """One row's aggregate over its scored tasks: `tasks` (in the group's order), `n_scores` = Σ seeds, the IQM and
    the mean of the pooled scores, each with its stratified-bootstrap interval."""

    row: Row
    tasks: tuple[str, ...]
    n_scores: int
    iqm: float
    iqm_low: float
    iqm_high: float
    mean: float
    mean_low: float
    mean_high: float


@dataclass(frozen=True)
class Improvement:
    """P(X > Y) of row `x` over row `y` over `tasks` (those both have scores on) and its interval."""

    x: Row
    y: Row
    tasks: tuple[str, ...]
    probability: float
    low: float
    high: float


@dataclass(frozen=True)
class GroupAggregate:
    """The aggregate view of one (profile, backend) group: `tasks` (all of the group's, in its order), `rows` (the
    learnt rows with at least one scored task, in the cells' order), `improvements[(x, y)]` for every ordered pair of
    distinct such rows sharing a task, `left_out`: (task, row, why) of each learnt cell without a score, and
    `short_oracles`: task → (its oracle's seeds, the most seeds of a cell it normalises) where the oracle has fewer."""

    profile: str
    backend: str
    tasks: tuple[str, ...]
    rows: list[RowAggregate]
    improvements: dict[tuple[Row, Row], Improvement]
    left_out: list[tuple[str, Row, str]] = field(default_factory=list)
    short_oracles: dict[str, tuple[int, int]] = field(default_factory=dict)
    n_resamples: int = AGGREGATE_RESAMPLES
    seed: int = AGGREGATE_SEED


def row_scores(cells: Sequence[CellSummary], reference: Sequence[str] = REFERENCE_MODELS
               ) -> tuple[dict[Row, dict[str, np.ndarray]], list[tuple[str, Row, str]]]:
    """row → task → `(S,)` normalised scores for the learnt rows of `cells` (rows and tasks in the cells' order),
    and the (task, row, why) of each learnt cell left out."""
    scores: dict[Row, dict[str, np.ndarray]] = {}
    left_out = []
    for cell in cells:
        if cell.model in reference:
            continue
        values = normalised_scores(cell)
        if values is None:
            left_out.append((cell.env, cell.row, normalisation_problem(cell)))
        else:
            scores.setdefault(cell.row, {})[cell.env] = values
    return scores, left_out


def short_oracles(cells: Sequence[CellSummary], reference: Sequence[str] = REFERENCE_MODELS
                  ) -> dict[str, tuple[int, int]]:
    """Task → (the oracle's seeds, the most seeds of a scored learnt cell it normalises), where the oracle has
    fewer (its seeds still running, as the walkers'): that task's scores rest on a rougher reference."""
    short: dict[str, tuple[int, int]] = {}
    for cell in cells:
        if cell.model not in reference and normalisation_problem(cell) is None and cell.oracle_seeds < cell.n_seeds:
            most = short.get(cell.env, (0, 0))[1]
            short[cell.env] = (cell.oracle_seeds, max(most, cell.n_seeds))
    return short


def aggregate_group(cells: Sequence[CellSummary], *, reference: Sequence[str] = REFERENCE_MODELS,
                    n_resamples: int = AGGREGATE_RESAMPLES, seed: int = AGGREGATE_SEED) -> GroupAggregate | None:
    """The aggregate of one (profile, backend) group's cells; None when the group has fewer than two tasks (nothing
    to aggregate across)."""
    if not cells:
        return None
    tasks = tuple(dict.fromkeys(c.env for c in cells))
    if len(tasks) < 2:
        return None
    scores, left_out = row_scores(cells, reference)
    rows = []
    for row, by_task in scores.items():
        strata = list(by_task.values())
        pooled = np.concatenate(strata)
        iqm_ci = stratified_interval(strata, iqm, n_resamples=n_resamples, seed=seed)
        mean_ci = stratified_interval(strata, mean, n_resamples=n_resamples, seed=seed)
        rows.append(RowAggregate(row=row, tasks=tuple(by_task), n_scores=int(pooled.size), iqm=iqm(pooled),
                                 iqm_low=iqm_ci[0], iqm_high=iqm_ci[1], mean=mean(pooled), mean_low=mean_ci[0],
                                 mean_high=mean_ci[1]))
    improvements = {}
    for x, x_tasks in scores.items():
        for y, y_tasks in scores.items():
            shared = tuple(t for t in x_tasks if t in y_tasks)
            if x == y or not shared:
                continue
            a, b = [x_tasks[t] for t in shared], [y_tasks[t] for t in shared]
            low, high = improvement_interval(a, b, n_resamples=n_resamples, seed=seed)
            improvements[(x, y)] = Improvement(x=x, y=y, tasks=shared, probability=probability_of_improvement(a, b),
                                               low=low, high=high)
    return GroupAggregate(profile=cells[0].profile, backend=cells[0].backend, tasks=tasks, rows=rows,
                          improvements=improvements, left_out=left_out,
                          short_oracles=short_oracles(cells, reference), n_resamples=n_resamples, seed=seed)


# -- a variant against its faithful row ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Estimate:
    """A statistic and its 95 % percentile bootstrap interval."""

    value: float
    low: float
    high: float


def difference_interval(x: Sequence[np.ndarray], y: Sequence[np.ndarray], statistic: Callable[..., np.ndarray], *,
                        n_resamples: int = AGGREGATE_RESAMPLES, seed: int = AGGREGATE_SEED,
                        confidence: float = CONFIDENCE) -> tuple[float, float]:
    """95 % percentile interval of `statistic(x) − statistic(y)` (`iqm`, `mean` of the pooled strata): X's and Y's
    seeds resampled independently, each within its strata (tasks), as two rows of separate runs are."""
    rng = np.random.default_rng(seed)
    a = statistic(stratified_resamples(x, n_resamples, rng), axis=-1)
    b = statistic(stratified_resamples(y, n_resamples, rng), axis=-1)
    return percentile_interval(np.asarray(a) - np.asarray(b), confidence)


@dataclass(frozen=True)
class VariantComparison:
    """A variant `row` against the faithful row of its model, `(model, '')`, on the tasks both ran.

    `return_change[task]`: the change in mean return, the mean of the variant's per-seed mean returns less the
    faithful row's, its interval from resampling each row's seeds; `seeds`, the fewest seeds of the variant's cells
    and of the faithful row's on those tasks. Over `tasks`, those where both have oracle-
    normalised scores: `variant_iqm` and `faithful_iqm`, their IQMs (stratified bootstrap), `score_change`, the
    change in IQM, and `improvement`, P(variant > faithful); None where the two share no scored task (the oracle,
    a task without an oracle run)."""

    row: Row
    return_change: dict[str, Estimate]
    seeds: tuple[int, int]
    tasks: tuple[str, ...] = ()
    variant_iqm: Estimate | None = None
    faithful_iqm: Estimate | None = None
    score_change: Estimate | None = None
    improvement: Estimate | None = None

    @property
    def faithful(self) -> Row:
        return (self.row[0], "")


def compare_variants(cells: Sequence[CellSummary], variants: Sequence[Row], *,
                     reference: Sequence[str] = REFERENCE_MODELS, n_resamples: int = AGGREGATE_RESAMPLES,
                     seed: int = AGGREGATE_SEED) -> list[VariantComparison]:
    """A `VariantComparison` of each of `variants` (rows with a variant other than '') that shares a task with its
    model's faithful row in `cells`, in the order of `variants`; the others are left out."""
    by_key = {(c.env, c.row): c for c in cells}
    scores, _ = row_scores(cells, reference)
    out = []
    for row in variants:
        faithful = (row[0], "")
        pairs = {c.env: (c, by_key[(c.env, faithful)]) for c in cells if c.row == row and (c.env, faithful) in by_key}
        if not row[1] or not pairs:
            continue
        changes = {}
        for env, (mine, theirs) in pairs.items():
            a, b = seed_returns(mine), seed_returns(theirs)
            low, high = difference_interval([a], [b], mean, n_resamples=n_resamples, seed=seed)
            changes[env] = Estimate(float(a.mean() - b.mean()), low, high)
        seeds = (min(mine.n_seeds for mine, _ in pairs.values()), min(theirs.n_seeds for _, theirs in pairs.values()))
        tasks = tuple(t for t in pairs if t in scores.get(row, {}) and t in scores.get(faithful, {}))
        if not tasks:
            out.append(VariantComparison(row=row, return_change=changes, seeds=seeds))
            continue
        x, y = [scores[row][t] for t in tasks], [scores[faithful][t] for t in tasks]

        def estimate(strata):
            return Estimate(iqm(np.concatenate(strata)),
                            *stratified_interval(strata, iqm, n_resamples=n_resamples, seed=seed))

        variant_iqm, faithful_iqm = estimate(x), estimate(y)
        out.append(VariantComparison(
            row=row, return_change=changes, seeds=seeds, tasks=tasks, variant_iqm=variant_iqm, faithful_iqm=faithful_iqm,
            score_change=Estimate(variant_iqm.value - faithful_iqm.value,
                                  *difference_interval(x, y, iqm, n_resamples=n_resamples, seed=seed)),
            improvement=Estimate(probability_of_improvement(x, y),
                                 *improvement_interval(x, y, n_resamples=n_resamples, seed=seed))))
    return out
