"""The `--record` options of `mbrl-mujoco run`, validated before any work; rerun itself is imported only when a
recording is asked for, so the command line starts without it.

    --record PATH.rrd          write a rerun recording of the run (open it with `rerun PATH.rrd`)
    --record-episodes WHICH    'last' (default), 'all', or episode numbers such as 0,5,10 (from 0, the random episode,
                               as the store, the tables and the plots count)
    --record-seed SEED         which of the run's seeds to record (default: the first)

The number of candidate plans drawn is the planner's own `planner.n_runners_up` (`--set planner.n_runners_up=5`).
"""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mbrl_mujoco.config import RunConfig
    from mbrl_mujoco.viz.recording import RerunRecorder



@dataclass(frozen=True)
class EpisodeSelection:
    """Which episodes to record: `mode` 'last', 'all', or 'list' (then `episodes`, counted from 0 as the store, the
    plots and the recording's `episode` timeline count them: episode 0 is the random one)."""

    mode: str = "last"
    episodes: frozenset[int] = frozenset()

    @classmethod
    def parse(cls, text: str | EpisodeSelection) -> EpisodeSelection:
        """'last', 'all', or comma-separated episode numbers (from 0) such as '0,5,10'."""
        if isinstance(text, EpisodeSelection):
            return text
        text = str(text).strip().lower()
        if text in ("last", "all"):
            return cls(text)
        try:
            episodes = frozenset(int(part) for part in text.split(","))
        except ValueError:
            raise ValueError(
                f"--record-episodes must be 'last', 'all' or comma-separated episode numbers like '0,5,10'; got {text!r}"
            ) from None
        if min(episodes) < 0:
            raise ValueError(f"--record-episodes numbers count from 0 (the first, random episode); got {text!r}")
        return cls("list", episodes)

    def __str__(self) -> str:
        return ",".join(map(str, sorted(self.episodes))) if self.mode == "list" else self.mode


RRD_MAGIC = b"RRF2"
"""The first bytes of a rerun recording file."""


def is_recording(path: Path) -> bool:
    """Whether the file at `path` (a link followed) starts as a rerun recording does; an empty file counts, since
    it holds nothing to lose."""
    with open(path, "rb") as f:
        head = f.read(len(RRD_MAGIC))
    return head in (b"", RRD_MAGIC)


def check_record_path(path: str | os.PathLike) -> Path:
    """`path` as a Path if a recording can be written there without destroying anything; else ValueError saying
    why (before any work): an existing file must be a rerun recording (a results store, a link to one or any other
    file is refused)."""
    path = Path(path)
    if path.suffix != ".rrd":
        raise ValueError(f"--record needs a path ending in .rrd (a rerun recording); got {str(path)!r}")
    try:
        path.stat()
    except FileNotFoundError:
        pass
    except OSError as err:  # a name too long, a folder that is a file
        raise ValueError(f"--record {str(path)[:80]!r}: {err.strerror or err}") from None
    folder = path.parent
    if not folder.is_dir():
        raise ValueError(f"--record {str(path)!r}: the folder {str(folder)!r} does not exist")
    if path.is_dir():
        raise ValueError(f"--record {str(path)!r} is a folder; give a file name ending in .rrd")
    if path.exists() and not path.is_file():  # reading a FIFO's first bytes would wait for a writer forever
        raise ValueError(f"--record {str(path)!r} is not a regular file (a FIFO, a device or a socket); give a file "
                         "name ending in .rrd")
    if path.exists() and not is_recording(path):
        raise ValueError(f"--record {str(path)!r} exists and is not a rerun recording (it would be overwritten); "
                         "give a new file name, or remove the file first")
    from mbrl_mujoco.results import write_error

    why = write_error(folder)
    if why is None and path.exists():
        try:
            with open(path, "ab"):
                pass
        except OSError as err:
            why = err.strerror or str(err)
    if why is not None:
        raise ValueError(f"--record {str(path)!r} cannot be written: {why}")
    return path


# ---------------------------------------------------------------------------------------------------------------
# Command-line glue, used by mbrl_mujoco.commands.run


def _argument_type(check):
    """An argparse `type` that shows `check`'s ValueError message (argparse would hide it)."""

    def convert(text: str):
        try:
            return check(text)
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None

    convert.__name__ = check.__name__
    return convert


def add_record_arguments(parser: argparse.ArgumentParser) -> None:
    """Add --record, --record-episodes and --record-seed to the `run` parser."""
    group = parser.add_argument_group("recording (rerun)")
    group.add_argument(
        "--record", type=_argument_type(check_record_path), metavar="PATH.rrd",
        help="write a rerun recording of planned versus executed trajectories; open it with `rerun PATH.rrd`",
    )
    group.add_argument(
        "--record-episodes", type=_argument_type(EpisodeSelection.parse), metavar="WHICH",
        help="episodes to record: last (default), all, or numbers such as 0,5,9, counted from 0 (the random first "
             "episode) as the store, `table` and `plot` count them",
    )
    group.add_argument("--record-seed", type=int, metavar="SEED", help="which of the run's seeds to record (default: the first)")


def record_observer(args: argparse.Namespace, config: RunConfig) -> RerunRecorder | None:
    """The recorder that the arguments ask for, or None; a choice the run cannot satisfy exits with a usage error."""
    parser: argparse.ArgumentParser = args.run_parser
    if args.record is None:
        for flag, value in (("--record-episodes", args.record_episodes), ("--record-seed", args.record_seed)):
            if value is not None:
                parser.error(f"{flag} needs --record PATH.rrd")
        return None
    results = getattr(args, "results", None)
    if results is not None and not args.no_store and Path(args.record).resolve() == Path(results).resolve():
        parser.error(f"--record {str(args.record)!r} is the results store (--results); give the recording its own file")
    seed = config.seeds[0] if args.record_seed is None else args.record_seed
    if seed not in config.seeds:
        parser.error(f"--record-seed {seed} is not one of the run's seeds {list(config.seeds)}")
    selection = args.record_episodes or EpisodeSelection()
    missing = sorted(e for e in selection.episodes if e >= config.episodes)
    if missing:
        parser.error(
            f"--record-episodes {selection}: the run has {config.episodes} episodes (0–{config.episodes - 1}), "
            f"so there is no episode {', '.join(map(str, missing))}"
        )
    from mbrl_mujoco.tasks import get_task
    from mbrl_mujoco.viz.recording import RerunRecorder

    return RerunRecorder(
        args.record,
        get_task(config.env, **config.task_options),
        episodes=selection,
        seed=seed,
        candidates=config.planner.n_runners_up,
    )
