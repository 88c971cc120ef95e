"""Whether a store holds what this code computes: its finished runs rerun here, each compared with its stored self.

A rerun is the stored configuration as this version reads it (`RunRecord.read_config`), with the same seeds (or a
subset) and the first E episodes, run by the grid into a scratch store under the stored run's thread count. Per
run the verdict is
- identical: every (seed, episode) return equal bit for bit;
- consistent: not identical, but the per-seed mean returns of rerun and stored are not told apart by Welch's
  two-sample t-test at level ALPHA (the statistic, its p-value and a bootstrap interval of the difference of
  means are reported beside it);
- inconsistent: told apart; or untestable: not identical and fewer than two seeds to test with.
What counts as passing depends on where the two ran: on the same platform (`machine.same_platform`, and the same
versions of the packages that compute) anything but identical fails, since the code promises the same numbers
there; elsewhere anything but identical or consistent fails. A run stored before platforms were recorded is
held to the weaker test.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from mbrl_mujoco.machine import platform_differences
from mbrl_mujoco.results import ResultsStore, RunRecord

ALPHA = 0.01
"""Level of the two-sample test: a rerun elsewhere is inconsistent when p < ALPHA."""
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 0
COMPUTING_PACKAGES = ("torch", "numpy", "scipy", "mujoco", "gymnasium", "dm-control", "pybullet")
"""Packages whose version can change a number (mbrl-mujoco's own is the code under test, not a platform; pybullet
counts for runs on its backend only)."""


@dataclass(frozen=True)
class Comparison:
    """A stored run and its rerun: `stored` and `rerun (S × E)` returns over the seeds and episodes compared."""

    stored_run: RunRecord
    rerun_run: RunRecord
    stored: np.ndarray
    rerun: np.ndarray

    @property
    def platform_differences(self) -> list[str]:
        """What differs between where the stored run and the rerun computed (`machine.platform_differences`, and
        the versions of the packages that compute); empty when nothing does."""
        packages = [name for name in COMPUTING_PACKAGES if name != "pybullet" or self.stored_run.backend == "pybullet"]
        differences = platform_differences(self.stored_run.platform, self.rerun_run.platform)
        return differences + [f"{name}: {self.stored_run.versions.get(name)} → {self.rerun_run.versions.get(name)}"
                              for name in packages
                              if self.stored_run.versions.get(name) != self.rerun_run.versions.get(name)]

    @property
    def same_platform(self) -> bool:
        return not self.platform_differences

    @property
    def identical(self) -> bool:
        return self.stored.shape == self.rerun.shape and bool(np.array_equal(self.stored, self.rerun))

    def test(self) -> tuple[float, float, float, tuple[float, float]]:
        """(difference of the mean per-seed returns rerun − stored, Welch's t, its two-sided p-value, the 95 %
        percentile bootstrap interval of the difference); NaN where fewer than two seeds allow no test."""
        a, b = self.rerun.mean(axis=1), self.stored.mean(axis=1)
        difference = float(a.mean() - b.mean())
        if min(a.size, b.size) < 2:
            return difference, math.nan, math.nan, (math.nan, math.nan)
        if a.std() == 0 and b.std() == 0:  # no spread: equal means are the same sample, others are not
            return difference, (0.0 if difference == 0 else math.inf), float(difference == 0), (difference, difference)
        from scipy.stats import bootstrap, ttest_ind

        welch = ttest_ind(a, b, equal_var=False)
        interval = bootstrap((a, b), lambda x, y, axis: x.mean(axis) - y.mean(axis), vectorized=True,
                             n_resamples=BOOTSTRAP_RESAMPLES, method="percentile", confidence_level=0.95,
                             rng=np.random.default_rng(BOOTSTRAP_SEED)).confidence_interval
        return difference, float(welch.statistic), float(welch.pvalue), (float(interval.low), float(interval.high))

    @property
    def verdict(self) -> str:
        if self.identical:
            return "identical"
        p = self.test()[2]
        if math.isnan(p):
            return "untestable"
        return "consistent" if p >= ALPHA else "inconsistent"

    @property
    def passed(self) -> bool:
        """Identical on the same platform; identical or consistent elsewhere."""
        return self.verdict == "identical" or (not self.same_platform and self.verdict == "consistent")


def select_runs(store: ResultsStore, *, envs: Sequence[str] | None = None, models: Sequence[str] | None = None,
                run_ids: Sequence[int] | None = None) -> list[RunRecord]:
    """The store's finished runs of these tasks and models (and ids), oldest first; ValueError naming what exists
    when nothing matches."""
    done = store.runs(status="done")
    chosen = [run for run in done if (envs is None or run.env in envs) and (models is None or run.model in models)
              and (run_ids is None or run.id in run_ids)]
    if run_ids is not None and (missing := sorted(set(run_ids) - {run.id for run in done})):
        raise ValueError(f"{store.path} has no finished run with id {', '.join(map(str, missing))}; its finished "
                         f"runs are {_id_ranges([run.id for run in done]) or 'none'}")
    if not chosen:
        cells = sorted({f"{run.env}/{run.model}" for run in done})
        raise ValueError(f"{store.path} has no finished run of the tasks and models asked for; it has "
                         f"{', '.join(cells) or 'none'}")
    return chosen


def rerun_config(run: RunRecord, *, seeds: Iterable[int] | None = None, episodes: int | None = None):
    """The RunConfig that reruns `run`: its configuration as this version reads it, with `seeds` (a subset of its
    own; all by default) and the first `episodes` (all by default). ValueError when it cannot be read or asked."""
    from mbrl_mujoco.config import config_from_dict

    try:
        config = config_from_dict(run.read_config)
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"run {run.id} ({run.env}/{run.model}) has a configuration this version cannot run: "
                         f"{err!r}") from None
    chosen = tuple(run.seeds) if seeds is None else tuple(s for s in run.seeds if s in set(seeds))
    if not chosen:
        raise ValueError(f"run {run.id} ({run.env}/{run.model}) ran seeds {run.seeds}, none of those asked for")
    return replace(config, seeds=chosen, episodes=min(episodes or config.episodes, config.episodes))


def rerun(store: ResultsStore, runs: Sequence[RunRecord], *, seeds: Iterable[int] | None = None,
          episodes: int | None = None, workers: int | None = None, threads: int | None = None, runner=None,
          progress_factory=None) -> list[Comparison]:
    """Rerun `runs` of `store` here (the grid's local executor, into a scratch store) and compare each with its
    stored episodes. `threads`: torch threads per rerun, by default each stored run's own (1 where not recorded);
    `workers` 0 reruns in this process. A rerun that fails raises RuntimeError with its error."""
    from mbrl_mujoco import grid
    from mbrl_mujoco.config import config_hash, config_to_dict

    configs = [rerun_config(run, seeds=seeds, episodes=episodes) for run in runs]
    by_threads: dict[int, dict[str, grid.Cell]] = {}  # runs of one configuration and seeds are rerun once
    for run, config in zip(runs, configs):
        n_threads = threads or (run.platform or {}).get("torch", {}).get("threads", 1)
        by_threads.setdefault(n_threads, {})[config_hash(config)] = grid.Cell(
            env=config.env, model=config.model.name, backend=config.backend, profile=config.profile, config=config,
            config_dict=config_to_dict(config), config_hash=config_hash(config), seeds=tuple(config.seeds),
            device=config.device, episodes=config.episodes)
    with tempfile.TemporaryDirectory(prefix="mbrl-reproduce-") as scratch, \
            ResultsStore(Path(scratch) / "rerun.db") as reruns:
        for n_threads, cells in by_threads.items():
            if workers == 0:
                executor = grid.InlineExecutor(n_threads)
            else:
                executor = grid.LocalExecutor(workers or max(1, min(len(cells), grid.available_cores() // n_threads)),
                                              n_threads)
            try:
                outcomes = grid.run_grid(reruns, list(cells.values()), executor, runner=runner or grid.default_runner,
                                         progress_factory=progress_factory)
            finally:
                executor.close()
            if failed := [o for o in outcomes if o.status not in ("done", "skipped")]:
                raise RuntimeError(f"the rerun of {failed[0].cell.label} {failed[0].status}: {failed[0].error}")
        again = {run.config_hash: run for run in reruns.runs(status="done")}
        comparisons = []
        for run, config in zip(runs, configs):
            rerun_run = again[config_hash(config)]
            stored = store.episodes(run.id)
            rows = [stored.seeds.index(seed) for seed in config.seeds]
            comparisons.append(Comparison(run, rerun_run, stored.returns[rows, :config.episodes],
                                          reruns.episodes(rerun_run.id).returns))
        return comparisons


def _id_ranges(ids: Sequence[int]) -> str:
    """'1-3, 7' for [1, 2, 3, 7]."""
    out, ids = [], sorted(ids)
    for i in ids:
        if out and i == out[-1][1] + 1:
            out[-1][1] = i
        else:
            out.append([i, i])
    return ", ".join(f"{a}-{b}" if a != b else f"{a}" for a, b in out)
