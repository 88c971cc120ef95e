"""`mbrl-mujoco run`: one cell (task × model × seeds) of the benchmark, every episode stored as it finishes."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from mbrl_mujoco.commands import DEFAULT_RESULTS, PLANNER_HELP, VARIANT_HELP, positive_int, seed_list, with_planner
from mbrl_mujoco.config import DEVICES, PROFILES, parse_set
from mbrl_mujoco.events import BaseObserver, EpisodeEvent
from mbrl_mujoco.names import BACKENDS, MODEL_ENTRY_POINTS as ENTRY_POINTS, MODEL_NAMES, VARIANTS
from mbrl_mujoco.tasks import TASK_NAMES
from mbrl_mujoco.viz.record_options import add_record_arguments, record_observer

if TYPE_CHECKING:
    import numpy as np

    from mbrl_mujoco.config import RunConfig

HELP = "Run one cell (task × model × seeds) of the benchmark and store every episode."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--env", required=True, metavar="ENV",
                        help=f"task: {', '.join(TASK_NAMES)}, an installed plugin's name or module:Class")
    parser.add_argument("--model", required=True, metavar="MODEL",
                        help=f"model: {', '.join(MODEL_NAMES)}, an installed plugin ({ENTRY_POINTS} entry point) "
                        "or module:Class")
    seeds = parser.add_mutually_exclusive_group()
    seeds.add_argument("--seeds", type=seed_list, help="comma-separated seeds, e.g. 0,1,2,3,4")
    seeds.add_argument("--n-seeds", type=positive_int, default=5, help="seeds 0 … N−1 (default 5)")
    parser.add_argument("--episodes", type=positive_int, help="episodes per seed, the first random (default: the profile's)")
    parser.add_argument("--profile", choices=PROFILES, default="paper", help="paper (faithful, default) or quick (laptop-sized)")
    parser.add_argument("--device", choices=DEVICES, default="auto", help="auto (cuda if visible, default), cpu or cuda")
    parser.add_argument("--backend", choices=BACKENDS, default="mujoco", help="simulator (default mujoco)")
    parser.add_argument("--variant", choices=VARIANTS, default=None, help=VARIANT_HELP)
    parser.add_argument("--planner", default=None, metavar="NAME", help=PLANNER_HELP)
    parser.add_argument("--results", type=Path, default=Path(DEFAULT_RESULTS), metavar="PATH", help=f"results store (default {DEFAULT_RESULTS})")
    parser.add_argument("--no-store", action="store_true", help="store nothing (a dry run that still prints the returns)")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", dest="settings",
        help="override a setting, e.g. planner.n_sequences=100, model.hidden=64,64, task_options.height_mode=mbbl "
        "(repeatable; `mbrl-mujoco models --keys` lists the keys)",
    )
    parser.add_argument("--threads", type=positive_int,
                        help="torch CPU threads (default: the cores not already busy, from the load average)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_record_arguments(parser)
    parser.set_defaults(run_parser=parser)


def resolve(args: argparse.Namespace) -> RunConfig:
    """The run's configuration from the parsed arguments; ValueError for anything invalid."""
    from mbrl_mujoco.profiles import resolve_config

    seeds = args.seeds if args.seeds is not None else tuple(range(args.n_seeds))
    return resolve_config(
        args.env, args.model, profile=args.profile, seeds=seeds, episodes=args.episodes,
        device=args.device, backend=args.backend, variant=args.variant,
        overrides=with_planner(parse_set(args.settings), args.planner),
    )


class ProgressBar(BaseObserver):
    """A tqdm bar over the run's episodes showing the latest episode's mean return over the seeds."""

    def __init__(self, config: RunConfig):
        self.config = config
        self.bar = None

    def on_run_start(self, config, seeds) -> None:
        from tqdm import tqdm

        label = f"{self.config.env}/{self.config.model.name} ×{len(seeds)}"
        self.bar = tqdm(total=self.config.episodes, desc=label, unit="ep", file=sys.stderr, dynamic_ncols=True)

    def on_episode(self, event: EpisodeEvent) -> None:
        import numpy as np

        self.bar.set_postfix(ret=f"{float(np.mean(event.returns)):.1f}", refresh=False)
        self.bar.update(1)

    def on_run_end(self, error) -> None:
        if self.bar is not None:
            self.bar.close()


class _Collect(BaseObserver):
    """The returns as they arrive, for the summary printed at the end (also after a failure)."""

    def __init__(self):
        self.returns: list[np.ndarray] = []

    def on_episode(self, event: EpisodeEvent) -> None:
        import numpy as np

        self.returns.append(np.asarray(event.returns))


def _open_store(args: argparse.Namespace):
    """The results store of `--results`, created if missing; a usage error if it cannot be used. As for `bench`,
    only the default store's folder is made for the user: a missing folder elsewhere is more likely a typo."""
    from mbrl_mujoco.results import ResultsStore, StoreError

    try:
        if args.results == Path(DEFAULT_RESULTS):
            args.results.parent.mkdir(parents=True, exist_ok=True)
        return ResultsStore(args.results)
    except (StoreError, OSError) as err:
        args.run_parser.error(f"cannot use results store {args.results}: {err}")


def main(args: argparse.Namespace) -> int:
    parser: argparse.ArgumentParser = args.run_parser
    try:
        config = resolve(args)
    except ValueError as err:
        parser.error(str(err))  # exits with status 2 before any work
    # Every option is checked before the store file is created: the recorder's options first.
    recorder = record_observer(args, config)
    progress = None if args.no_progress else ProgressBar(config)
    store = None if args.no_store else _open_store(args)
    import torch

    from mbrl_mujoco.grid import free_cores

    torch.set_num_threads(args.threads or free_cores())

    import numpy as np

    from mbrl_mujoco.config import config_hash, config_to_dict
    from mbrl_mujoco.loop import run_cell
    from mbrl_mujoco.results import StoreWriter

    writer = None if store is None else StoreWriter(store, config_to_dict(config), config.seeds,
                                                    config_hash=config_hash(config))
    collect = _Collect()
    try:
        run_cell(config, [o for o in (writer, progress, recorder, collect) if o is not None])
    except KeyboardInterrupt:
        print("\ninterrupted; the episodes finished so far are stored", file=sys.stderr)
        return 130
    except Exception as err:  # recorded by the store writer with its traceback
        print(f"run failed after {len(collect.returns)} episodes: {type(err).__name__}: {err}", file=sys.stderr)
        return 1
    finally:
        if store is not None:
            store.close()
    _summary(config, np.stack(collect.returns), None if args.no_store else args.results)
    return 0


def _summary(config: RunConfig, returns: np.ndarray, results: Path | None) -> None:
    """Mean return over all episodes and seeds ± its standard error (the paper's Table 1), then per seed."""
    from mbrl_mujoco.statistics import pooled_mean_se

    mean, sem, _ = pooled_mean_se(returns)
    print(
        f"{config.env} / {config.model.name} ({config.profile}): mean return {mean:.2f} ± {sem:.2f} "
        f"over {returns.shape[0]} episodes × {returns.shape[1]} seeds"
    )
    for seed, row in zip(config.seeds, returns.T):
        print(f"  seed {seed}: mean {row.mean():.2f}, last episode {row[-1]:.2f}")
    if results is not None:
        print(f"stored in {results}")
