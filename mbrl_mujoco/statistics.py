"""What the `table` and `plot` commands report from a results store: per cell, the pooled returns, per-seed
bootstrap intervals, learning curves and sample efficiency (`summarize`). The store itself (`results`) keeps
names, not classes; here the stored configurations meet the profiles, to name each run's variant."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from mbrl_mujoco.config import canonical_json, config_from_dict
from mbrl_mujoco.machine import describe
from mbrl_mujoco.models import MODEL_NAMES
from mbrl_mujoco.profiles import held_variants, variant_label, variant_of
from mbrl_mujoco.results import ResultsStore, RunEpisodes, RunRecord, StoreError
from mbrl_mujoco.tasks import DEFAULT_VARIANT, TASK_NAMES, task_class

SAMPLE_EFFICIENCY_FRACTION = 0.8
"""Sample efficiency: episodes until the seed-mean return first reaches this fraction of the way random → oracle."""
FAITHFUL = "faithful"
"""The backend selection `summarize(backend=FAITHFUL)`: each task's runs on its variant's `Task.faithful_backend`
(the paper's walkers on PyBullet, every other task on MuJoCo), one group across engines."""
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 0


@dataclass(frozen=True)
class CellSummary:
    """One finished cell (env × model × backend × profile: its latest `done` run, pooled with earlier runs of the same
    configuration and other seeds, `run_ids`) and its statistics; `config_hash` is the latest run's.

    Returns `returns (S × E)` over seeds and episodes. The paper's statistic: `mean` of all S·E returns and `se`, the
    standard error of that pooled sample, `std(ddof=1) / sqrt(S·E)` (`count` = S·E). Beside it, over seeds:
    `se_seed = std(per-seed means, ddof=1) / sqrt(S)`, a 95 % percentile bootstrap interval of the mean of the
    per-seed means (`ci_low`, `ci_high`; NaN with one seed), and `robustness`, the seed-to-seed standard deviation
    of the per-seed mean returns (ddof=1). `curve_mean`, `curve_std (E,)`: the learning curve over seeds (std with
    ddof=1; zero with one seed). `episodes_to_threshold`: see `summarize`. Times are wall-clock seconds of the whole cell
    (its seeds run together, summed over its runs where seeds ran separately); `diagnostics` name → mean over seeds and episodes where defined.
    """

    run_ids: tuple[int, ...]
    env: str
    model: str
    backend: str
    """The backend its runs ran on, or FAITHFUL for a cell selected as its task's faithful engine (`engine`)."""
    profile: str
    config_hash: str
    variant: str
    """What differs from the profile's own configuration (`profiles.variant_label`); '' for the profile's own."""
    held: tuple[str, ...]
    """The named bundles whose settings the cell's configuration already has (`profiles.held_variants`)."""
    returns: np.ndarray
    count: int
    mean: float
    se: float
    se_seed: float
    ci_low: float
    ci_high: float
    robustness: float
    curve_mean: np.ndarray
    curve_std: np.ndarray
    wall: float
    wall_per_episode: float
    timing: dict[str, float]
    diagnostics: dict[str, float]
    episodes_to_threshold: int | None = None
    random_return: float = math.nan
    oracle_return: float = math.nan
    oracle_seeds: int = 0
    """Seeds of the oracle cell whose planned mean is `oracle_return` (0 where there is none)."""
    episode_diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    """name → `(S × E)`: every stored diagnostic per seed and episode (NaN where not defined: episode 0 is
    measured before any model)."""
    engine: str = ""
    """The backend its runs ran on ('' where that is `backend` itself)."""
    platforms: tuple[str, ...] = ()
    """Where its runs computed (`machine.describe`, one entry per distinct platform; 'not recorded' for runs
    stored before platforms were)."""

    @property
    def n_seeds(self) -> int:
        return int(self.returns.shape[0])

    @property
    def n_episodes(self) -> int:
        return int(self.returns.shape[1])

    @property
    def planned_mean(self) -> float:
        """The mean return of its planned episodes (1 onward: episode 0 is random) over seeds; of its one episode
        where it has only one."""
        planned = self.returns[:, 1:] if self.n_episodes > 1 else self.returns
        return float(planned.mean())

    @property
    def row(self) -> tuple[str, str]:
        """(model, variant): the cell's row in a table."""
        return (self.model, self.variant)

    @property
    def seed_diagnostics(self) -> dict[str, np.ndarray]:
        """name → `(S,)`: each seed's median of the diagnostic over the episodes where it is defined, NaN where it
        never is."""
        return {name: np.array([np.median(row[np.isfinite(row)]) if np.isfinite(row).any() else math.nan
                                for row in values]) for name, values in self.episode_diagnostics.items()}

    @property
    def pooled(self) -> bool:
        """Whether the cell pools several runs (seeds run separately), so its wall-clock is their sum."""
        return len(self.run_ids) > 1


def pooled_mean_se(returns: np.ndarray) -> tuple[float, float, int]:
    """The paper's statistic: mean of every (seed, episode) return and the standard error of that pooled sample."""
    flat = np.asarray(returns, dtype=float).reshape(-1)
    n = flat.size
    se = float(flat.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return float(flat.mean()), se, n


def seed_statistics(returns: np.ndarray) -> tuple[float, float, float, float]:
    """(se over seeds, bootstrap 95 % CI low, high, seed-to-seed std) from the per-seed mean returns."""
    per_seed = np.asarray(returns, dtype=float).mean(axis=1)
    if per_seed.size < 2:
        return math.nan, math.nan, math.nan, math.nan
    std = float(per_seed.std(ddof=1))
    se = std / math.sqrt(per_seed.size)
    if std == 0.0:
        low = high = float(per_seed[0])
    else:
        from scipy.stats import bootstrap

        ci = bootstrap((per_seed,), np.mean, confidence_level=0.95, n_resamples=BOOTSTRAP_RESAMPLES,
                       method="percentile", vectorized=True,
                       rng=np.random.default_rng(BOOTSTRAP_SEED)).confidence_interval
        low, high = float(ci.low), float(ci.high)
    return se, low, high, std


def episodes_to_threshold(curve: np.ndarray, random_return: float, oracle_return: float,
                          fraction: float = SAMPLE_EFFICIENCY_FRACTION) -> int | None:
    """Index of the first episode whose seed-mean return reaches `random + fraction·(oracle − random)`: the number
    of episodes the model needed before it (0 would be the random episode itself). None when never reached or
    when the oracle is not above the random policy."""
    if not (math.isfinite(random_return) and math.isfinite(oracle_return)) or oracle_return <= random_return:
        return None
    threshold = random_return + fraction * (oracle_return - random_return)
    hits = np.flatnonzero(np.asarray(curve) >= threshold)
    return int(hits[0]) if hits.size else None


def pooled_runs(runs: Sequence[RunRecord]) -> list[RunRecord]:
    """The finished runs (oldest first) of one cell variant (equal `identity`) that its summary pools: the latest
    run, and the earlier runs whose seeds no later pooled run covers (a seed run twice counts once, its latest
    run)."""
    pooled, covered = [], set()
    for run in reversed(runs):
        if covered.isdisjoint(run.seeds):
            pooled.append(run)
            covered.update(run.seeds)
    return pooled


def pool_episodes(parts: Sequence[RunEpisodes]) -> RunEpisodes:
    """Runs of disjoint seeds as one, rows sorted by seed: returns and diagnostics stacked, and the per-episode
    wall-clock and time split summed (the cost of running every seed, separately or in lockstep)."""
    if len({part.returns.shape[1] for part in parts}) > 1:
        raise StoreError(f"pooled runs have different episode counts: {[part.returns.shape[1] for part in parts]}")
    seeds = [seed for part in parts for seed in part.seeds]
    order = np.argsort(seeds, kind="stable")

    def stack(rows: list[np.ndarray]) -> np.ndarray:
        return np.concatenate(rows)[order]

    names = sorted({name for part in parts for name in part.diagnostics})
    blank = [np.full(part.returns.shape, np.nan) for part in parts]
    return RunEpisodes(
        seeds=[seeds[i] for i in order],
        returns=stack([part.returns for part in parts]),
        wall=np.sum([part.wall for part in parts], axis=0),
        timing={name: np.sum([part.timing[name] for part in parts], axis=0)
                for name in parts[0].timing if all(name in part.timing for part in parts)},
        diagnostics={name: stack([part.diagnostics.get(name, empty) for part, empty in zip(parts, blank)])
                     for name in names},
    )


def summarize(store: ResultsStore, *, profile: str | None = None, backend: str | None = None) -> list[CellSummary]:
    """A CellSummary per cell variant with a finished run, sorted by (profile, backend, env, model, variant). Runs
    that differ in any setting (seeds and device aside: `RunRecord.identity`) are different variants and never
    replace one another. A variant's summary is its latest finished run pooled with its earlier runs of other
    seeds (`pooled_runs`): `bench --seeds` runs a long cell a few seeds at a time.

    Sample efficiency per (profile, backend, env, task options): the random policy's return is the mean of
    episode 0 (random for every model) over every seed of every model on the task; the oracle's return is its mean
    over episodes 1… (the planned ones; episode 0 when it ran only one) and seeds, from the oracle of the same task
    options (its profile's own where there are several). Without an oracle run the field stays None. An oracle run of
    fewer episodes than its profile's, alone on its task, is the profile's own row (`_oracles_of_fewer_episodes`).
    """
    faithful = backend == FAITHFUL
    by_variant: dict[tuple[str, str, str, str, str], list[RunRecord]] = {}
    for run in store.runs(status="done", profile=profile, backend=None if faithful else backend):
        if not faithful or run.backend == faithful_backend(run):
            by_variant.setdefault((*run.cell, run.identity), []).append(run)  # runs come oldest first
    labels, held, settings = {}, {}, {}
    for key, runs in by_variant.items():
        labels[key], held[key], settings[key] = _variant(runs[-1])
    for key in _oracles_of_fewer_episodes(settings):
        labels[key] = ""
    keys = sorted(by_variant, key=lambda k: (_cell_order(k[:4]), labels[k] != "", labels[k]))
    cells = []
    for key in keys:
        runs = pooled_runs(by_variant[key])
        eps = pool_episodes([store.episodes(run.id) for run in runs])
        returns = eps.returns
        complete = ~np.isnan(returns).any(axis=0)
        if not complete.all():
            ids = ", ".join(str(run.id) for run in runs)
            raise StoreError(f"run(s) {ids} ({key[0]}/{key[1]}) marked done but missing episodes; rerun with --force")
        mean, se, count = pooled_mean_se(returns)
        se_seed, low, high, robust = seed_statistics(returns)
        timing = {name: float(np.nansum(values)) for name, values in eps.timing.items() if name != "wall"}
        wall = float(np.nansum(eps.wall))
        diagnostics = {name: _nanmean(values) for name, values in sorted(eps.diagnostics.items())}
        cells.append(CellSummary(
            run_ids=tuple(sorted(run.id for run in runs)), env=key[0], model=key[1],
            backend=FAITHFUL if faithful else key[2], engine=key[2] if faithful else "", profile=key[3],
            config_hash=runs[0].config_hash, variant=labels[key], held=held[key], returns=returns, count=count,
            mean=mean, se=se, se_seed=se_seed,
            ci_low=low, ci_high=high, robustness=robust, curve_mean=returns.mean(axis=0),
            curve_std=returns.std(axis=0, ddof=1) if returns.shape[0] > 1 else np.zeros(returns.shape[1]), wall=wall, wall_per_episode=wall / returns.shape[1], timing=timing,
            diagnostics=diagnostics, episode_diagnostics=dict(sorted(eps.diagnostics.items())), platforms=tuple(dict.fromkeys(describe(run.platform) for run in runs)),
        ))
    return _with_sample_efficiency(cells, [canonical_json(by_variant[key][-1].config.get("task_options", {}))
                                           for key in keys])


def faithful_backend(run: RunRecord) -> str:
    """The `Task.faithful_backend` of a stored run's task variant; a task this version does not know is MuJoCo's."""
    options = run.config.get("task_options", {})
    try:
        return task_class(run.env, options.get("variant", DEFAULT_VARIANT)).faithful_backend
    except (ValueError, KeyError, ImportError):
        return "mujoco"


def _variant(run: RunRecord) -> tuple[str, tuple[str, ...], frozenset[str]]:
    """(`profiles.variant_label`, `profiles.held_variants`, the settings of `profiles.variant_of`) of a stored run;
    ('', (), ∅) for a run this version cannot resolve (a configuration that is not a RunConfig's, a task or profile
    it does not know)."""
    try:
        config = config_from_dict(run.config)
        return variant_label(config), held_variants(config), frozenset(variant_of(config))
    except (ValueError, KeyError, TypeError):
        return "", (), frozenset()


def _oracles_of_fewer_episodes(settings: dict[tuple, frozenset[str]]) -> list[tuple]:
    """The keys of the oracle's variants that stand for its profile's own row: on a task without an oracle run of
    the profile's own configuration, its one variant that differs from it in the episode count alone (the walkers'
    oracle runs 11 of the learners' 100). The oracle does not learn, so fewer episodes only measure its mean less
    precisely; the tables say how many it ran (`viz.tables._mean_se`) and its curve stops there."""
    rows: dict[tuple, list[tuple]] = {}
    for key, differing in settings.items():  # keys: (env, model, backend, profile, identity)
        if key[1] == "oracle" and differing <= {"episodes"}:
            rows.setdefault(key[:4], []).append(key)
    return [keys[0] for keys in rows.values() if len(keys) == 1 and settings[keys[0]]]


def _with_sample_efficiency(cells: list[CellSummary], task_options: list[str]) -> list[CellSummary]:
    groups: dict[tuple[str, str, str, str], list[int]] = {}
    for i, (cell, options) in enumerate(zip(cells, task_options)):
        groups.setdefault((cell.profile, cell.backend, cell.env, options), []).append(i)
    out = list(cells)
    for members in groups.values():
        group = [cells[i] for i in members]
        random_return = float(np.concatenate([c.returns[:, 0] for c in group]).mean())
        oracle = sorted((c for c in group if c.model == "oracle"), key=lambda c: c.variant != "")
        oracle_return = oracle[0].planned_mean if oracle else math.nan
        oracle_seeds = oracle[0].n_seeds if oracle else 0
        for i, c in zip(members, group):
            out[i] = (replace(c, random_return=random_return, oracle_return=oracle_return, oracle_seeds=oracle_seeds,
                               episodes_to_threshold=episodes_to_threshold(c.curve_mean, random_return, oracle_return)))
    return out


def _nanmean(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(finite.mean()) if finite.size else math.nan


def _cell_order(key: tuple[str, str, str, str]) -> tuple:
    """Tasks and models in their registry order (the paper's), unknown names after them alphabetically."""
    env, model, backend, profile = key

    def rank(name: str, names: tuple[str, ...]) -> tuple[int, str]:
        return (names.index(name), "") if name in names else (len(names), name)

    return (profile, backend, rank(env, TASK_NAMES), rank(model, MODEL_NAMES))
