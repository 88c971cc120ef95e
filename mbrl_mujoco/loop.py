"""The MBRL loop of DESIGN §2 (the paper's Algorithm 4) for S seeds in lockstep in one process.

Per episode: (after the first) train the model on each seed's whole replay buffer, then run the full horizon,
at every step planning by random shooting or, with probability ε, exploring; then measure how well the model
(trained before this episode) predicted the episode it just saw, and report the episode to the observers.
"""

from __future__ import annotations

import hashlib
import io
import os
import sys
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from mbrl_mujoco.config import RunConfig, config_to_dict
from mbrl_mujoco.events import EpisodeEvent, Observer, StepEvent
from mbrl_mujoco.models import model_class
from mbrl_mujoco.models.base import DynamicsModel
from mbrl_mujoco.planning import planner_class
from mbrl_mujoco.planning.exploration import Explorer
from mbrl_mujoco.seeding import seed_streams
from mbrl_mujoco.sim import make_sim
from mbrl_mujoco.tasks import Task, get_task


class ReplayBuffer:
    """The last `capacity` transitions (s, a, s') of each of S seeds, as ring-buffer tensors `(S × capacity × dim)`.

    The seeds run in lockstep, so every seed holds the same number of transitions and one tensor serves them all.
    Kept in float64 (the simulator's precision, a few hundred kB) so that the delta targets s' − s are formed before
    any rounding to a float32 model's precision.
    """

    def __init__(self, n_seeds: int, capacity: int, obs_dim: int, act_dim: int, *, device, dtype=torch.float64):
        self.capacity = capacity
        self.obs = torch.zeros(n_seeds, capacity, obs_dim, device=device, dtype=dtype)
        self.actions = torch.zeros(n_seeds, capacity, act_dim, device=device, dtype=dtype)
        self.next_obs = torch.zeros(n_seeds, capacity, obs_dim, device=device, dtype=dtype)
        self._next = 0  # slot the next transition goes to
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def extend(self, obs: torch.Tensor, actions: torch.Tensor, next_obs: torch.Tensor) -> None:
        """Append T transitions per seed, `(S × T × dim)` each, oldest first; beyond capacity the oldest go."""
        t = obs.shape[1]
        keep = min(t, self.capacity)
        slots = (self._next + torch.arange(t - keep, t, device=self.obs.device)) % self.capacity
        for store, new in ((self.obs, obs), (self.actions, actions), (self.next_obs, next_obs)):
            store[:, slots] = new[:, t - keep :].to(store)
        self._next = (self._next + t) % self.capacity
        self._size = min(self._size + t, self.capacity)

    def state_dict(self) -> dict:
        return {"obs": self.obs, "actions": self.actions, "next_obs": self.next_obs, "next": self._next,
                "size": self._size}

    def load_state_dict(self, state: dict) -> None:
        """Restore `state_dict`'s state into a buffer of the same shape; ValueError naming what does not fit."""
        from mbrl_mujoco.models.base import check_fits

        check_fits(state, self.state_dict(), "buffer")
        if not (0 <= state["next"] < self.capacity and 0 <= state["size"] <= self.capacity):
            raise ValueError(f"buffer.next and buffer.size should lie in [0, {self.capacity}]")
        self.obs, self.actions, self.next_obs = (state[k].to(self.obs.device) for k in ("obs", "actions", "next_obs"))
        self._next, self._size = state["next"], state["size"]

    def transitions(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(obs, actions, next_obs), each `(S × len × dim)`, oldest first."""
        if self._size < self.capacity:
            order = slice(0, self._size)
        else:
            order = (self._next + torch.arange(self.capacity, device=self.obs.device)) % self.capacity
        return self.obs[:, order], self.actions[:, order], self.next_obs[:, order]

    def training_data(self, dtype: torch.dtype | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Model inputs [s, a] `(S × len × in_dim)` and delta targets s' − s `(S × len × obs_dim)`, oldest first,
        in `dtype` (default the buffer's)."""
        obs, actions, next_obs = self.transitions()
        inputs, targets = torch.cat([obs, actions], dim=-1), next_obs - obs
        return (inputs, targets) if dtype is None else (inputs.to(dtype), targets.to(dtype))


def prediction_diagnostics(
    model: DynamicsModel,
    obs: torch.Tensor,
    actions: torch.Tensor,
    next_obs: torch.Tensor,
    horizon: int,
    physics: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """How well `model` predicts one episode `obs, actions, next_obs (S × T × dim)`, per seed `(S,)`:

    - `one_step_mse`: MSE in observation space of the one-step prediction of every transition;
    - `open_loop_mse`: MSE after `horizon` steps predicted open-loop from every start along the executed actions
      (the predictive mean fed back, as the planner does), over all starts; NaN if the episode is shorter;
    - `nll`: Gaussian negative log-likelihood per observation dimension of the true next state under the predicted
      mean and total variance (epistemic + aleatoric), averaged over transitions and dimensions;
    - `coverage_95`: fraction of true next-state coordinates inside the predicted central 95 % interval, and
      `coverage_50`, `_80`, `_90`, `_99` the same for the other levels of COVERAGE_LEVELS (a calibration curve).

    `nll` and the coverages are NaN for a model without variances. A model that predicts only from the physics
    state (the oracle) is measured through `imagine` from `physics (S × T × nstate)`, the state before each step.
    """
    s, t, _ = obs.shape
    if model.predicts_from_state:
        if physics is None:
            raise ValueError(f"{type(model).__name__} predicts only from the physics state: pass physics=")
        return _imagined_diagnostics(model, obs, actions, next_obs, horizon, physics)
    pred = model.predict(torch.cat([obs, actions], dim=-1), variance=True)
    error = next_obs - (obs + pred.mean)
    out = {"one_step_mse": (error**2).mean(dim=(1, 2))}
    terms = [v for v in (pred.epistemic, pred.aleatoric) if v is not None]
    if terms:
        var = sum(terms).clamp_min(torch.finfo(obs.dtype).tiny)
        out["nll"] = (0.5 * (torch.log(2 * torch.pi * var) + error**2 / var)).mean(dim=(1, 2))
        for level, z in COVERAGE_LEVELS.items():
            out[f"coverage_{level}"] = (error.abs() <= z * var.sqrt()).to(obs.dtype).mean(dim=(1, 2))
    if t >= horizon:
        starts = torch.arange(t - horizon + 1, device=obs.device)
        state = obs[:, starts]
        for k in range(horizon):
            state = state + model.predict(torch.cat([state, actions[:, starts + k]], dim=-1), variance=False).mean
        out["open_loop_mse"] = ((state - next_obs[:, starts + horizon - 1]) ** 2).mean(dim=(1, 2))
    return _per_seed(out, s)


COVERAGE_LEVELS = {50: 0.6744897501960817, 80: 1.2815515655446004, 90: 1.6448536269514722, 95: 1.959964,
                   99: 2.5758293035489004}
"""Percent → half-width of the central interval of a standard normal at that level (scipy.special.ndtri; 95 %
as it was first recorded)."""

DIAGNOSTICS = ("one_step_mse", "open_loop_mse", "nll", *(f"coverage_{level}" for level in COVERAGE_LEVELS))


def _per_seed(values: dict[str, torch.Tensor], n_seeds: int) -> dict[str, np.ndarray]:
    """Every diagnostic as a float64 host array `(S,)`, NaN for the ones not in `values`."""
    return {
        k: values[k].detach().to("cpu", torch.float64).numpy() if k in values else np.full(n_seeds, np.nan)
        for k in DIAGNOSTICS
    }


def _imagined_diagnostics(model, obs, actions, next_obs, horizon, physics) -> dict[str, np.ndarray]:
    """`prediction_diagnostics` for a model without `predict`: one imagined rollout per start (no variances)."""
    s, t, _ = obs.shape
    one_step, open_loop = [], []
    for i in range(t):
        steps = min(horizon, t - i)
        model.observe_state(physics[:, i])
        imagined = model.imagine(obs[:, i], actions[:, None, i : i + steps])[:, 0]
        one_step.append(((imagined[:, 0] - next_obs[:, i]) ** 2).mean(dim=-1))
        if steps == horizon:
            open_loop.append(((imagined[:, -1] - next_obs[:, i + horizon - 1]) ** 2).mean(dim=-1))
    out = {"one_step_mse": torch.stack(one_step, dim=1).mean(dim=1)}
    if open_loop:
        out["open_loop_mse"] = torch.stack(open_loop, dim=1).mean(dim=1)
    return _per_seed(out, s)


def _untrained_diagnostics(n_seeds: int) -> dict[str, np.ndarray]:
    return {k: np.full(n_seeds, np.nan) for k in (*DIAGNOSTICS, "train_epochs", "train_loss", "val_loss")}


def _fit_diagnostics(report) -> dict[str, np.ndarray]:
    """The fit report per seed `(S,)` (mean over ensemble members where it has them)."""

    def per_seed(x) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        return x.reshape(x.shape[0], -1).mean(axis=1)

    return {
        "train_epochs": per_seed(report.epochs),
        "train_loss": per_seed(report.train_loss),
        "val_loss": per_seed(report.val_loss),
    }


@dataclass
class CellResult:
    """What `run_cell` returns: returns `(episodes × S)`, and per episode its diagnostics and timing."""

    seeds: tuple[int, ...]
    returns: np.ndarray
    diagnostics: list[dict[str, np.ndarray]] = field(default_factory=list)
    timing: list[dict[str, float]] = field(default_factory=list)


def build_model(config: RunConfig, task: Task, generators: Sequence[torch.Generator]) -> DynamicsModel:
    """The cell's batched model: one parameter set per seed, on the run's device and dtype (a model that predicts
    from the simulator's state, the oracle, is also told which simulator)."""
    cls = model_class(config.model.name)
    return cls.for_task(
        task,
        **({"backend": config.backend} if cls.predicts_from_state else {}),
        config=config.model,
        generators=list(generators),
        device=config.device,
        dtype=config.torch_dtype,
        capacity=config.buffer_size,
    )


CHECKPOINT_FORMAT = 1
"""The layout of a checkpoint's dictionary (`_loop_state`); a file of another is set aside."""


@dataclass(frozen=True)
class CheckpointRecord:
    """What the results store records of a checkpoint, in the transaction that stores its last episode: the
    episodes it holds and the SHA-256 of its bytes."""

    episodes: int
    sha256: str


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: unrecorded, not the recorded bytes, unreadable, or not of this cell."""


class OtherKey(CheckpointError):
    """A checkpoint sound in every other way, written under another key (bench: another code revision)."""

    def __init__(self, key: object):
        super().__init__("it belongs to another configuration or code revision")
        self.key = key


@dataclass(frozen=True)
class Checkpoint:
    """Where a cell's loop state goes after every episode, so that a cell stopped mid-way (a killed bench, the end
    of a session) goes on after its last finished episode, with the numbers it would have had.

    A checkpoint is `torch.save` of tensors and plain values only (`_loop_state`: the model's `state_dict` with its
    optimiser and scalers, the replay buffer, every seed's random streams and the episodes so far), read back with
    `torch.load(weights_only=True)`, which builds no object of any other kind and so executes nothing. The planner
    keeps nothing from one episode to the next (`reset`), and its and the explorer's random streams are the seeds'.
    The simulator is not in it, as every episode resets it. A resumed run rebuilds every component from its
    configuration and loads the state into it, so a state that does not fit (other shapes, counts, types) is
    refused.

    Files are `<path>.<episodes>.pt`; the one before the newest is kept until the next is written, so that a run
    stopped between writing a checkpoint and storing its episode still has the one the store recorded. `key` says
    which run a file belongs to (bench: the configuration's hash and the code's revision). With `checked` (bench),
    only the file that `record` names (the store's `CheckpointRecord`) with exactly the recorded bytes is read;
    without it (`run_cell` alone, no store) the newest file that reads as a checkpoint of this key. A file that
    fails any check is set aside (renamed `….set-aside`) with a warning naming it, and the run starts over.
    """

    path: Path
    key: str
    record: CheckpointRecord | None = None
    checked: bool = False

    @property
    def name(self) -> str:
        return self.path.name

    def file(self, episodes: int) -> Path:
        return self.path.with_name(f"{self.path.name}.{episodes}.pt")

    def files(self) -> dict[int, Path]:
        """The checkpoint files of this run on disk, by the episodes their names say they hold."""
        found = {}
        for file in self.path.parent.glob(f"{self.path.name}.*.pt"):
            count = file.name[len(self.path.name) + 1 : -3]
            if count.isdigit():
                found[int(count)] = file
        return found

    def load(self, *, set_aside: bool = True) -> dict | None:
        """The state to resume from, checked as the class says, or None (none, or one that failed a check: set
        aside with a warning unless `set_aside` is False, for a look that must change nothing)."""
        files = self.files()
        if self.checked:
            if self.record is None:
                if set_aside:
                    for file in files.values():
                        self.set_aside(file, "the results store records no checkpoint of this run")
                return None
            wanted = self.file(self.record.episodes)
            if set_aside:  # the one before the recorded one, or one whose episode was never stored: superseded
                for file in files.values():
                    if file != wanted:
                        file.unlink(missing_ok=True)
        for file in self._candidates(files):
            try:
                return self._read(file)
            except CheckpointError as err:
                if set_aside:
                    self.set_aside(file, str(err))
        return None

    def other_key(self) -> object | None:
        """The key of the file `load` would resume from where that file passes every check but the key's (it
        was written under another key, and `load` would set it aside and start over); None otherwise (nothing to
        resume from, or a file it would resume from). Changes nothing."""
        keys = []
        for file in self._candidates(self.files()):
            try:
                self._read(file)
                return None
            except OtherKey as err:
                keys.append(err.key)
            except CheckpointError:
                pass
        return keys[0] if keys else None

    def _candidates(self, files: dict[int, Path]) -> list[Path]:
        """The files `load` tries, in order: the recorded one alone where `checked` (none if a finished run removed
        it: the record stays, naming bytes nobody has), else every one, the newest first."""
        if self.checked:
            wanted = None if self.record is None else self.file(self.record.episodes)
            return [wanted] if wanted is not None and wanted.exists() else []
        return [files[k] for k in sorted(files, reverse=True)]

    def _read(self, file: Path) -> dict:
        try:
            data = file.read_bytes()
        except OSError as err:
            raise CheckpointError(f"it cannot be read ({err.strerror or err})") from None
        return self.parse(data, file)

    def parse(self, data: bytes, file: Path) -> dict:
        """The state in `data`, the bytes of `file`, once every check of the class passes; CheckpointError if not."""
        if self.checked and hashlib.sha256(data).hexdigest() != self.record.sha256:
            raise CheckpointError("its bytes are not those the results store recorded (damaged or changed)")
        try:
            state = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
        except Exception as err:  # noqa: BLE001  torch raises many kinds on a file it cannot read safely
            reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise CheckpointError(f"it is not a checkpoint of tensors and plain values ({reason[:200]})") from None
        if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
            raise CheckpointError(f"it is not a checkpoint of format {CHECKPOINT_FORMAT}")
        if state.get("key") != self.key:
            raise OtherKey(state.get("key"))
        episodes = state.get("episodes")
        expected = self.record.episodes if self.checked else int(file.name[len(self.path.name) + 1 : -3])
        if type(episodes) is not int or episodes != expected:
            raise CheckpointError(f"it says it holds {episodes!r} episodes, its record {expected}")
        return state

    def set_aside(self, file: Path, reason: str) -> None:
        """Rename `file` out of the way (kept for a look, never read again), with a warning naming it."""
        aside = file.with_name(file.name + ".set-aside")
        try:
            os.replace(file, aside)
            where = f"set aside as {aside.name}"
        except OSError as err:
            where = f"left in place ({err.strerror or err})"
        print(f"checkpoint {file} is not used: {reason}; {where}, and the run starts over", file=sys.stderr)

    def save(self, state: dict) -> CheckpointRecord:
        """Write `state` (with the key and format) as the checkpoint of `state['episodes']` episodes, once whole on
        disk, then remove the ones before the previous; its record for the store. An OSError (a full disk) leaves
        no partial file behind and the earlier checkpoints as they were."""
        episodes = int(state["episodes"])
        if (odd := _not_plain(state, "state")) is not None:
            raise TypeError(f"{odd} is neither a tensor nor a plain value, so a checkpoint could not be read back")
        buffer = io.BytesIO()
        torch.save({**state, "format": CHECKPOINT_FORMAT, "key": self.key}, buffer)
        data = buffer.getvalue()
        target = self.file(episodes)
        part = target.with_name(target.name + ".part")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            _write_file(part, data)
            os.replace(part, target)
            _sync_folder(target.parent)
        except OSError as err:
            part.unlink(missing_ok=True)
            if err.filename is None:  # a failed write names no file; the message should
                raise OSError(err.errno, err.strerror, str(target)) from err
            raise
        for count, file in self.files().items():
            if count < episodes - 1 or count > episodes:
                file.unlink(missing_ok=True)
        return CheckpointRecord(episodes, hashlib.sha256(data).hexdigest())

    def remove(self) -> None:
        for file in self.files().values():
            file.unlink(missing_ok=True)


def _not_plain(value, where: str) -> str | None:
    """Where in `value` something other than tensors, numbers, strings, None and lists, tuples and dicts of them
    is (what `torch.load(weights_only=True)` reads back), or None."""
    if value is None or isinstance(value, (torch.Tensor, bool, int, float, str)):
        return None
    if isinstance(value, (list, tuple)):
        return next((w for i, v in enumerate(value) if (w := _not_plain(v, f"{where}[{i}]")) is not None), None)
    if isinstance(value, dict):
        return next((w for k, v in value.items() if (w := _not_plain(v, f"{where}.{k}")) is not None), None)
    return f"{where} (a {type(value).__name__})"


def _write_file(path: Path, data: bytes) -> None:
    """Write `data` to `path` and flush it to the disk (a checkpoint must be whole before it replaces the last)."""
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def _sync_folder(folder: Path) -> None:
    """Flush `folder`'s entries to the disk, so that a rename into it outlasts a crash (the file's own fsync does
    not), before the store records the checkpoint it names."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _loop_state(episodes: int, streams, model: DynamicsModel, buffer: ReplayBuffer, result: CellResult) -> dict:
    """Everything a resumed run needs, as tensors and plain values (see `Checkpoint`)."""
    return {
        "episodes": episodes,
        "streams": [{"reset": s.reset.bit_generator.state, "coin": s.coin.bit_generator.state,
                     "candidates": s.candidates.get_state(), "planner": s.planner.get_state(),
                     "model": s.model.get_state()} for s in streams],
        "model": model.state_dict(),
        "buffer": buffer.state_dict(),
        "result": {"returns": torch.from_numpy(result.returns[:episodes].copy()),
                   "diagnostics": [{k: torch.from_numpy(np.asarray(v, dtype=np.float64)) for k, v in d.items()}
                                   for d in result.diagnostics[:episodes]],
                   "timing": [dict(t) for t in result.timing[:episodes]]},
    }


def _restore(state: dict, config: RunConfig, streams, model: DynamicsModel, buffer: ReplayBuffer,
             result: CellResult) -> int:
    """Load `state` into the freshly built components; the episodes it holds. ValueError (or what torch and numpy
    raise on a state of the wrong form) when it does not fit this cell."""
    episodes = state["episodes"]
    if not 0 < episodes < config.episodes:
        raise ValueError(f"it holds {episodes} episodes of a run of {config.episodes}")
    saved_streams, saved = state["streams"], state["result"]
    if not isinstance(saved_streams, list) or len(saved_streams) != len(streams):
        raise ValueError(f"it holds random streams for {len(saved_streams)} seeds, the cell has {len(streams)}")
    n_seeds = len(streams)
    returns = saved["returns"]
    if (not isinstance(returns, torch.Tensor) or returns.dtype != torch.float64
            or tuple(returns.shape) != (episodes, n_seeds)):
        raise ValueError(f"its returns are not {episodes} × {n_seeds} float64")
    if len(saved["diagnostics"]) != episodes or len(saved["timing"]) != episodes:
        raise ValueError(f"its diagnostics and timings are not of {episodes} episodes")
    diagnostics = []
    for d in saved["diagnostics"]:
        if not all(isinstance(v, torch.Tensor) and tuple(v.shape) == (n_seeds,) for v in d.values()):
            raise ValueError("its diagnostics are not one value per seed")
        diagnostics.append({k: v.numpy().copy() for k, v in d.items()})
    timing = [{str(k): float(v) for k, v in t.items()} for t in saved["timing"]]
    for stream, saved_stream in zip(streams, saved_streams):
        stream.reset.bit_generator.state = saved_stream["reset"]
        stream.coin.bit_generator.state = saved_stream["coin"]
        for name in ("candidates", "planner", "model"):
            getattr(stream, name).set_state(saved_stream[name])
    model.load_state_dict(state["model"])
    buffer.load_state_dict(state["buffer"])
    result.returns[:episodes] = returns.numpy()
    result.diagnostics[:] = diagnostics
    result.timing[:] = timing
    return episodes


def run_cell(config: RunConfig, observers: Sequence[Observer] = (), checkpoint: Checkpoint | None = None) -> CellResult:
    """Run one cell: `config.seeds` in lockstep for `config.episodes` episodes, reporting to `observers`.

    Any exception (a diverged model included) is reported to `on_run_end(error)` and re-raised; the episodes
    reported before it stay reported. With a `checkpoint`, the loop's state is saved after every episode and a
    saved state resumes the run: its episodes are reported again (a store gets the whole run), then the rest run.
    The checkpoint is removed once the run has finished, and kept when it stops (Ctrl-C, a kill, a failure, which
    would come again at the same episode). Observers of every step (recordings) get no checkpoint: the steps of the
    episodes before it are not in it.
    """
    for observer in observers:
        observer.on_run_start(config_to_dict(config), list(config.seeds))
    if any(getattr(o, "wants_steps", False) for o in observers):
        checkpoint = None
    try:
        result = _run(config, observers, checkpoint)
    except BaseException as error:
        for observer in observers:
            observer.on_run_end(error)
        raise
    if checkpoint is not None:
        checkpoint.remove()
    for observer in observers:
        observer.on_run_end(None)
    return result


def _run(config: RunConfig, observers: Sequence[Observer], checkpoint: Checkpoint | None) -> CellResult:
    task = get_task(config.env, **config.task_options)
    with make_sim(task, len(config.seeds), config.backend) as sim:
        return _episodes(config, observers, task, sim, checkpoint)


def _episodes(config: RunConfig, observers: Sequence[Observer], task: Task, sim,
              checkpoint: Checkpoint | None = None) -> CellResult:
    device, dtype = torch.device(config.device), config.torch_dtype
    horizon = task.horizon if config.episode_steps is None else config.episode_steps
    step_observers = [o for o in observers if getattr(o, "wants_steps", False)]

    def build():
        streams = seed_streams(config.seeds, device)
        n_seeds = len(streams)
        model = build_model(config, task, [s.model for s in streams])
        planner = planner_class(config.planner.name)(task, model, config.planner, [s.planner for s in streams])
        explorer = Explorer(task, model, config.planner, [s.coin for s in streams], [s.candidates for s in streams])
        buffer = ReplayBuffer(n_seeds, config.buffer_size, task.obs_dim, task.act_dim, device=device)
        result = CellResult(seeds=config.seeds, returns=np.zeros((config.episodes, n_seeds)))
        return streams, model, planner, explorer, buffer, result

    streams, model, planner, explorer, buffer, result = build()
    n_seeds = len(streams)
    if checkpoint is not None and model.state_attributes is None:
        print(f"{type(model).__name__} does not declare its state (DynamicsModel.state_attributes, state_dict); "
              "this run keeps no checkpoint", file=sys.stderr)
        checkpoint = None
    first = 0
    saved = checkpoint.load() if checkpoint is not None else None
    if saved is not None:
        try:
            first = _restore(saved, config, streams, model, buffer, result)
        except Exception as err:  # noqa: BLE001  whatever a state of the wrong form makes torch or numpy raise
            checkpoint.set_aside(checkpoint.file(saved["episodes"]), f"it does not fit this cell ({err})")
            streams, model, planner, explorer, buffer, result = build()  # nothing of the failed load may remain
            first = 0
        for episode in range(first):
            event = EpisodeEvent(episode, result.returns[episode].copy(), result.diagnostics[episode],
                                 result.timing[episode], replayed=True)
            for observer in observers:
                observer.on_episode(event)

    # Episode arrays on the host in float64: the simulator's own precision, for the returns and the buffer.
    ep_obs = np.zeros((n_seeds, horizon, task.obs_dim))
    ep_actions = np.zeros((n_seeds, horizon, task.act_dim))
    ep_next = np.zeros((n_seeds, horizon, task.obs_dim))
    ep_physics = np.zeros((n_seeds, horizon, sim.get_state().shape[1]))  # the state before each step
    for episode in range(first, config.episodes):
        clock: dict[str, float] = defaultdict(float)
        start = time.perf_counter()
        diagnostics = _untrained_diagnostics(n_seeds)
        if episode > 0:
            tic = time.perf_counter()
            diagnostics.update(_fit_diagnostics(model.fit(*buffer.training_data(dtype))))
            clock["training"] += time.perf_counter() - tic

        tic = time.perf_counter()
        planner.reset()
        obs = sim.reset([s.reset for s in streams], episode)
        clock["simulation"] += time.perf_counter() - tic
        for step in range(horizon):
            physics = ep_physics[:, step] = sim.get_state()
            tic = time.perf_counter()
            explored = explorer.coin(episode)
            if episode == 0:
                plan = None
                action = explorer.random_action().to("cpu", torch.float64).numpy()
            else:
                obs_t = torch.as_tensor(obs, device=device, dtype=dtype)
                model.observe_state(physics)  # the oracle plans from it; learnt models ignore it
                with torch.no_grad():
                    plan = planner(obs_t, uncertainty=bool(step_observers))
                    exploration = explorer(obs_t, explored)
                action = plan.actions[:, 0].copy()
                if exploration is not None:
                    action[explored] = exploration.to("cpu", torch.float64).numpy()[explored]
            toc = time.perf_counter()
            clock["planning"] += toc - tic

            next_obs = sim.step(action)
            ep_obs[:, step], ep_actions[:, step], ep_next[:, step] = obs, action, next_obs
            clock["simulation"] += time.perf_counter() - toc
            if step_observers:
                reward = task.reward(torch.from_numpy(obs), torch.from_numpy(action)).numpy()
                event = StepEvent(
                    episode=episode,
                    step=step,
                    obs=obs.copy(),
                    action=action.copy(),
                    reward=reward,
                    next_obs=next_obs.copy(),
                    explored=explored,
                    plan=plan,
                    physics=sim.get_state(),
                )
                for observer in step_observers:
                    observer.on_step(event)
            obs = next_obs

        # The paper's return: Σ_t r(s_t, a_t) from the observation before each step and the action taken.
        returns = task.reward(torch.from_numpy(ep_obs), torch.from_numpy(ep_actions)).sum(dim=-1).numpy()
        episode_data = [torch.as_tensor(x, device=device, dtype=dtype) for x in (ep_obs, ep_actions, ep_next)]
        tic = time.perf_counter()
        if episode > 0:
            with torch.no_grad():
                diagnostics.update(
                    prediction_diagnostics(model, *episode_data, config.eval_horizon, physics=ep_physics)
                )
        clock["diagnostics"] += time.perf_counter() - tic
        buffer.extend(*[torch.as_tensor(x, device=device) for x in (ep_obs, ep_actions, ep_next)])
        clock["wall"] = time.perf_counter() - start

        result.returns[episode] = returns
        result.diagnostics.append(diagnostics)
        result.timing.append(dict(clock))
        record, failure = None, None
        if checkpoint is not None and episode + 1 < config.episodes:
            try:
                record = checkpoint.save(_loop_state(episode + 1, streams, model, buffer, result))
            except OSError as err:
                failure = err  # after the episode is reported: a full disk must not cost the episode itself
            except TypeError as err:  # a plugin model's state of another kind
                print(f"checkpoint {checkpoint.path}: {err}; this run keeps none", file=sys.stderr)
                checkpoint = None
        event = EpisodeEvent(episode=episode, returns=returns.copy(), diagnostics=diagnostics, timing=dict(clock),
                             checkpoint=None if record is None else (checkpoint.name, record.episodes, record.sha256))
        for observer in observers:
            observer.on_episode(event)
        if failure is not None:
            raise failure
    return result
