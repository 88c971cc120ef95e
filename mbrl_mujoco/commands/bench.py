"""`mbrl-mujoco bench`: run the benchmark grid (tasks × models, seeds in lockstep) into the results store, resumably."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from mbrl_mujoco.commands import DEFAULT_RESULTS, PLANNER_HELP, VARIANT_HELP, positive_int, seed_list, with_planner
from mbrl_mujoco.config import DEVICES, PROFILES
from mbrl_mujoco.names import BACKENDS, VARIANTS

HELP = "run the benchmark grid (tasks × models) into a results store; re-running resumes where it stopped"

EXECUTORS = ("local", "ray")
ASK_ABOVE_CORE_HOURS = 1.0
"""A grid whose estimated work (`profiles.cost_estimate`) is larger starts only with --yes."""
ESTIMATE_BAND = "0.6 to 3 times the true time"
"""How far `profiles.cost_estimate` is from the committed cells' times (tests/test_bench.py checks it)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--envs", default="all", metavar="LIST|all",
                        help="comma-separated tasks, or 'all' (default: all six)")
    parser.add_argument("--models", default="all", metavar="LIST|all",
                        help="comma-separated models (built-in, plugin or module:Class), or 'all' (default: every built-in "
                        "model, the oracle included)")
    seeds = parser.add_mutually_exclusive_group()
    seeds.add_argument("--n-seeds", type=positive_int, default=5, help="seeds 0 … N−1 per cell, run in lockstep (default: 5)")
    seeds.add_argument("--seeds", type=seed_list, default=None, metavar="LIST",
                       help="these seeds instead, e.g. 3 or 2,3: a long cell can be run a few seeds at a time, and "
                            "`table` pools the cell's runs of disjoint seeds")
    parser.add_argument("--profile", default="paper", choices=PROFILES,
                        help="paper (full size, default) or quick (minutes on a laptop)")
    parser.add_argument("--backend", default="mujoco", choices=BACKENDS, help="simulator backend (default: mujoco)")
    parser.add_argument("--device", default="auto", choices=DEVICES, help="auto, cpu or cuda (default: auto)")
    parser.add_argument("--episodes", type=positive_int, default=None, help="episodes per seed (default: the profile's)")
    parser.add_argument("--variant", choices=VARIANTS, default=None, help=VARIANT_HELP)
    parser.add_argument("--planner", default=None, metavar="NAME", help=PLANNER_HELP)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a configuration value in every cell, e.g. --set planner.n_sequences=100")
    parser.add_argument("--executor", default="local", choices=EXECUTORS,
                        help="local: a process pool on this machine (default); ray: one Ray task per cell")
    parser.add_argument("--workers", type=int, default=None,
                        help="local executor: worker processes (default: one per core, one on a GPU); "
                             "0 runs the cells in this process, for debugging")
    parser.add_argument("--threads", type=positive_int, default=None,
                        help="torch threads per cell (default: the cores not already busy / workers locally, 1 per Ray task)")
    parser.add_argument("--ray-address", default=None, metavar="ADDR",
                        help="join this Ray cluster ('auto' or host:port); default: start a local head on 127.0.0.1")
    parser.add_argument("--results", default=DEFAULT_RESULTS, help=f"results store (default: {DEFAULT_RESULTS})")
    parser.add_argument("--force", action="store_true", help="redo every cell, even finished ones")
    parser.add_argument("--start-over", action="store_true",
                        help="run a cell whose interrupted run's recorded checkpoint is missing or of another code "
                             "revision from its first episode, replacing the episodes stored (without it, bench "
                             "refuses to start such a cell)")
    parser.add_argument("--yes", action="store_true",
                        help=f"start even a grid estimated at more than {ASK_ABOVE_CORE_HOURS:g} core-hour(s) of work")
    parser.add_argument("--dry-run", action="store_true",
                        help="list the cells still to run, each with its estimated work, and run nothing")
    # Tests inject a stand-in for the loop's run_cell as MODULE:FUNCTION (a picklable module-level function).
    parser.add_argument("--cell-runner", default=None, help=argparse.SUPPRESS)


def parse_names(text: str, valid: Sequence[str], what: str, *, other: Callable[[str], object] | None = None
                ) -> list[str]:
    """'a,b' → ['a', 'b'] checked against `valid` ('all' → every valid name); ValueError names the valid ones.
    `other`, where given, checks each name outside `valid` instead (a plugin, a `module:Class`), raising ValueError
    for a bad one."""
    text = text.strip()
    if text == "all":
        return list(valid)
    names = list(dict.fromkeys(name.strip() for name in text.split(",") if name.strip()))
    if not names:
        raise ValueError(f"the list of {what}s is empty; give names separated by commas or 'all' "
                         f"(valid {what}s: {', '.join(valid)})")
    unknown = [name for name in names if name not in valid]
    if other is not None:
        for name in unknown:
            other(name)
        return names
    if unknown:
        raise ValueError(f"unknown {what}{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))}; "
                         f"valid {what}s: {', '.join(valid)}")
    return names


def load_runner(spec: str | None, results: Path, *, ray: bool) -> Callable:
    """The cell runner: `--cell-runner MODULE:FUNCTION` (tests), else the loop with a checkpoint per run in the
    folder `<store>.checkpoints` beside the store; Ray's workers, which may run on other machines, keep none."""
    from mbrl_mujoco.grid import CheckpointedRunner, default_runner

    if spec is None:
        if ray:
            return default_runner
        folder = results.with_name(results.name + ".checkpoints")
        if folder.exists() and not folder.is_dir():
            raise ValueError(f"{folder} is not a folder, and bench keeps its checkpoints there; move it away")
        return CheckpointedRunner(folder)
    from mbrl_mujoco.plugins import import_target

    return import_target(spec, label=f"--cell-runner {spec!r}")


def config_resolver(args: argparse.Namespace, overrides: dict[str, str]) -> Callable[[str, str], Any]:
    """(env, model) → Cell, through profiles.resolve_config with the command's profile, seeds and overrides. A grid's
    `model.<field>` setting goes to the models that read that field (`config.uses_setting`); the others run as
    their profile has them."""
    from mbrl_mujoco.config import config_hash, config_to_dict
    from mbrl_mujoco.profiles import resolve_config, uses_setting
    from mbrl_mujoco.grid import Cell

    seeds = args.seeds or tuple(range(args.n_seeds))

    def resolve(env: str, model: str) -> Cell:
        config = resolve_config(env, model, profile=args.profile, seeds=seeds, episodes=args.episodes,
                                device=args.device, backend=args.backend, variant=args.variant,
                                overrides={k: v for k, v in overrides.items() if uses_setting(model, k)})
        return Cell(env=config.env, model=config.model.name, backend=config.backend, profile=config.profile,
                    config=config, config_dict=config_to_dict(config), config_hash=config_hash(config),
                    seeds=tuple(config.seeds), device=config.device, episodes=config.episodes)

    return resolve


def main(args: argparse.Namespace) -> int:
    from mbrl_mujoco import grid
    from mbrl_mujoco.config import parse_set
    from mbrl_mujoco.profiles import uses_setting
    from mbrl_mujoco.models import MODEL_NAMES, model_class
    from mbrl_mujoco.results import ResultsStore, StoreError, check_store_path
    from mbrl_mujoco.tasks import TASK_NAMES, task_class

    # Everything that can be wrong with the request is checked here, before any cell starts.
    try:
        envs = parse_names(args.envs, TASK_NAMES, "task", other=task_class)
        models = parse_names(args.models, MODEL_NAMES, "model", other=model_class)
        if args.workers is not None and args.workers < 0:
            raise ValueError(f"--workers must be 0 (run in this process) or more, got {args.workers}")
        overrides = with_planner(parse_set(args.overrides), args.planner)
        check_store_path(args.results, reserve=len(".checkpoints"))  # before any look at it or beside it
        runner = load_runner(args.cell_runner, Path(args.results), ray=args.executor == "ray")
        unused = [key for key in overrides if not any(uses_setting(model, key) for model in models)]
        if unused:
            raise ValueError(f"no model of the grid ({', '.join(models)}) uses the setting{'s' if len(unused) > 1 else ''} "
                             f"{', '.join(unused)}")
        cells = grid.make_cells(envs, models, config_resolver(args, overrides))
        if args.executor == "ray":
            grid.import_ray()
        results = Path(args.results)
        runner = with_records(runner, results)
        if args.dry_run:
            print_plan(cells, results, runner, force=args.force)
            return 0
        to_run = planned(cells, results, force=args.force).to_run
        if not (args.force or args.start_over):
            check_resumable(to_run, runner, results)
        check_cost(to_run, runner, args)
        if args.results == DEFAULT_RESULTS:
            results.parent.mkdir(parents=True, exist_ok=True)  # only the default folder is made for the user
        store = ResultsStore(results)
    except (ValueError, StoreError, RuntimeError) as err:
        print(f"mbrl-mujoco bench: error: {err}", file=sys.stderr)
        return 2

    with store:
        if args.executor == "ray":
            try:
                executor = grid.RayExecutor(args.ray_address, threads=args.threads or 1)
            except RuntimeError as err:
                print(f"mbrl-mujoco bench: error: {err}", file=sys.stderr)
                return 2
        elif args.workers == 0:
            executor = grid.InlineExecutor(args.threads or grid.free_cores())
        else:
            workers = args.workers or grid.default_workers(len(cells), cells[0].device)
            threads = args.threads or max(1, grid.free_cores() // workers)
            executor = grid.LocalExecutor(workers, threads)
        try:
            outcomes = grid.run_grid(store, cells, executor, runner=runner, force=args.force,
                                     progress_factory=GridProgress)
        except StoreError as err:  # a write the store refused: the grid stops, what was stored is intact
            print(f"mbrl-mujoco bench: error: {err}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print("\ninterrupted: finished episodes are stored and the cells that were running are marked "
                  "interrupted; run the same command again to resume", file=sys.stderr)
            return 130
        finally:
            executor.close()
    print_summary(outcomes, store.path)
    return 1 if any(outcome.status in ("failed", "interrupted") for outcome in outcomes) else 0


def with_records(runner: Callable, results: Path) -> Callable:
    """bench's own runner given the store's records of its checkpoints (none while the store does not exist)."""
    from dataclasses import replace

    from mbrl_mujoco.grid import CheckpointedRunner
    from mbrl_mujoco.results import ResultsStore

    if not isinstance(runner, CheckpointedRunner) or not results.exists():
        return runner
    with ResultsStore(results, readonly=True) as store:
        return replace(runner, records=store.checkpoint_records())


def planned(cells, results: Path, *, force: bool):
    """What the store at `results` says of `cells` (all of them to run when it does not exist yet)."""
    from mbrl_mujoco import grid
    from mbrl_mujoco.results import ResultsStore

    if not results.exists():
        return grid.Schedule(to_run=list(cells), done=[], replaces=[[] for _ in cells], leftovers=[])
    with ResultsStore(results, readonly=True) as store:
        return grid.schedule(store, cells, force=force)


def print_plan(cells, results: Path, runner: Callable, *, force: bool) -> None:
    """--dry-run: each cell still to run with its estimated work (of the episodes its checkpoint does not hold),
    then the totals."""
    plan = planned(cells, results, force=force)
    starts = [resumes_at(runner, cell) for cell in plan.to_run]
    costs = [remaining_cost(cell, start) for cell, start in zip(plan.to_run, starts)]
    width = max((len(cell.label) for cell in plan.to_run), default=10)
    for cell, start, cost in zip(plan.to_run, starts, costs):
        seeds = ",".join(map(str, cell.seeds))
        resumed = f" ({start} in its checkpoint)" if start else ""
        if why := why_not_resumed(runner, cell):
            resumed = f" (starts over: {why}; bench refuses without --start-over)"
        print(f"  {cell.label:<{width}}  seeds {seeds:<10} {cell.episodes:>4} episodes{resumed}  {cost:6.2f} core-hours")
    taken = f", {len(plan.taken)} being run by another bench" if plan.taken else ""
    print(f"bench: would run {len(plan.to_run)} cells, estimated at {sum(costs):.1f} core-hours ({ESTIMATE_BAND}); "
          f"{len(plan.done)} finished earlier{taken}; results in {results}")


def check_cost(to_run, runner: Callable, args: argparse.Namespace) -> None:
    """Print the estimated work of the cells still to run, `to_run`, less the episodes their checkpoints hold;
    refuse, with ValueError, to start more than ASK_ABOVE_CORE_HOURS of it without --yes."""
    hours = sum(remaining_cost(cell, resumes_at(runner, cell)) for cell in to_run)
    print(f"bench: estimated work {hours:.1f} core-hours on a CPU like the development machine's ({ESTIMATE_BAND})",
          file=sys.stderr)
    if hours > ASK_ABOVE_CORE_HOURS and not args.yes:
        raise ValueError(f"this grid is estimated at {hours:.1f} core-hours (more than {ASK_ABOVE_CORE_HOURS:g}); "
                         f"add --yes to start it, or run fewer cells (--envs, --models), seeds (--seeds) or the quick "
                         f"profile (--profile quick)")


def check_resumable(cells, runner: Callable, results: Path) -> None:
    """Refuse, with ValueError, to start a cell whose interrupted run would start over from its first episode,
    replacing the episodes stored (hours of a long cell), though the store records a checkpoint of it: one that
    another code revision wrote (an install of that revision goes on from it) or whose file is missing."""
    from mbrl_mujoco.results import git_revision

    stale = [(cell, why) for cell in cells if (why := why_not_resumed(runner, cell))]
    if stale:
        lines = "; ".join(f"{cell.label} seeds {','.join(map(str, cell.seeds))}: {why}" for cell, why in stale)
        raise ValueError(f"interrupted runs would start over from their first episode, replacing the episodes "
                         f"stored ({lines}); resume them with an install of the revision that wrote a checkpoint "
                         f"(this one is {git_revision() or 'unknown'}) or with the missing files put back (a "
                         f"committed store and its checkpoints: git checkout -- {results} {results}.checkpoints), "
                         f"or add --start-over to run them again from their first episode")


def why_not_resumed(runner: Callable, cell) -> str | None:
    """Why `cell` starts over though the store records its checkpoint (`CheckpointedRunner`); None where it does
    not, or the runner keeps no checkpoints."""
    from mbrl_mujoco.grid import CheckpointedRunner

    return runner.why_not_resumed(cell.config) if isinstance(runner, CheckpointedRunner) else None


def resumes_at(runner: Callable, cell) -> int:
    """The episodes of `cell` that `runner` will not run again: those its checkpoint holds under bench's own
    runner, none under any other."""
    from mbrl_mujoco.grid import CheckpointedRunner

    return runner.resumes_at(cell.config) if isinstance(runner, CheckpointedRunner) else 0


def remaining_cost(cell, start: int) -> float:
    """Estimated core-hours of `cell`'s episodes from `start` on."""
    from mbrl_mujoco.profiles import cost_estimate

    return cost_estimate(cell.config, start=start) / 3600


class GridProgress:
    """Cells done, running and left, with an estimate of the time remaining from the episodes still to run.

    A tqdm bar over episodes on a terminal; plain lines otherwise, e.g. in logs: one per cell started and ended,
    and one with the episodes done at most every `LINE_EVERY_S` while cells run (a paper-profile cell can take
    hours).
    """

    LINE_EVERY_S = 600.0

    def __init__(self, plan, stream=sys.stderr):
        from tqdm import tqdm

        self.stream = stream
        self.left = len(plan.to_run)
        self.running = 0
        self.done = 0
        self.failed = 0
        self.total_episodes = sum(cell.episodes for cell in plan.to_run)
        self.episodes_done = self.episodes_run = 0
        self.t0 = self.last_line = time.perf_counter()
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.bar = tqdm(total=self.total_episodes, unit="episode", file=stream, disable=not self.tty,
                        dynamic_ncols=True, smoothing=0.05)
        skipped, taken = len(plan.done), len(plan.taken)
        self._line(f"grid: {len(plan.to_run)} cells to run ({self.total_episodes} episodes)"
                   + (f", {skipped} finished earlier and skipped" if skipped else "")
                   + (f", {taken} being run by another bench" if taken else ""))

    def _status(self) -> str:
        return (f"{self.done} done, {self.running} running, {self.left} left"
                + (f", {self.failed} failed" if self.failed else "") + f", ETA {self._eta()}")

    def _eta(self) -> str:
        if self.episodes_run == 0:
            return "?"
        elapsed = time.perf_counter() - self.t0
        return _duration(elapsed / self.episodes_run * (self.total_episodes - self.episodes_done))

    def _line(self, text: str) -> None:
        self.last_line = time.perf_counter()
        if self.tty:
            self.bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def cell_started(self, cell) -> None:
        self.left -= 1
        self.running += 1
        self._line(f"[{self._status()}] started {cell.label}")
        self.bar.set_postfix_str(self._status())

    def cell_taken(self, cell) -> None:
        self.left -= 1
        self.total_episodes -= cell.episodes
        self.bar.total = self.total_episodes
        self._line(f"[{self._status()}] skipped {cell.label}: another bench took it")

    def episode_done(self, cell, *, replayed: bool = False) -> None:
        """One more episode of `cell` stored; a `replayed` one (from a checkpoint, not run now) does not count
        towards the rate of the time remaining."""
        self.episodes_done += 1
        self.episodes_run += not replayed
        self.bar.update(1)
        self.bar.set_postfix_str(self._status(), refresh=False)
        if not self.tty and time.perf_counter() - self.last_line >= self.LINE_EVERY_S:
            self._line(f"[{self._status()}] {self.episodes_done} of {self.total_episodes} episodes")

    def cell_ended(self, cell, outcome) -> None:
        self.running -= 1
        # a failed cell's unrun episodes no longer count towards the time remaining
        self.total_episodes -= cell.episodes - outcome.episodes
        self.bar.total = self.total_episodes
        if outcome.status == "failed":
            self.failed += 1
            cause = (outcome.error or "").strip().splitlines()[-1:] or ["?"]
            self._line(f"[{self._status()}] FAILED {cell.label} after {_duration(outcome.seconds)}: {cause[0]}")
        else:
            self.done += 1
            self._line(f"[{self._status()}] finished {cell.label} in {_duration(outcome.seconds)}")
        self.bar.set_postfix_str(self._status())

    def close(self) -> None:
        self.bar.close()


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds}s"
    if seconds < 3600:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"


def print_summary(outcomes, path) -> None:
    """One line per cell that ran or failed, then the counts."""
    counts = {status: sum(o.status == status for o in outcomes)
              for status in ("done", "skipped", "taken", "failed", "interrupted")}
    width = max((len(o.cell.label) for o in outcomes), default=10)
    for outcome in outcomes:
        if outcome.status in ("skipped", "taken"):
            continue
        line = f"  {outcome.cell.label:<{width}}  {outcome.status:<7}  {outcome.episodes:>4} episodes  {_duration(outcome.seconds):>7}"
        if outcome.error:
            line += "  " + outcome.error.strip().splitlines()[-1]
        print(line)
    print(f"bench: {counts['done']} cells run, {counts['skipped']} finished earlier, {counts['failed']} failed"
          + (f", {counts['taken']} run by another bench" if counts["taken"] else "")
          + (f", {counts['interrupted']} interrupted" if counts["interrupted"] else "") + f"; results in {path}")
