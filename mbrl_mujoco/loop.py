"""The MBRL loop of DESIGN §2 (the paper's Algorithm 4) for S seeds in lockstep in one process.

Per episode: (after the first) train the model on each seed's whole replay buffer, then run the full horizon,
at every step planning by random shooting or, with probability ε, exploring; then measure how well the model
(trained before this episode) predicted the episode it just saw, and report the episode to the observers.
"""

from __future__ import annotations

import os
import pickle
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


@dataclass(frozen=True)
class Checkpoint:
    """Where a cell's loop state goes after every episode, so that a cell stopped mid-way (a killed bench, the end
    of a session) goes on after its last finished episode, with the numbers it would have had.

    The state is one pickle of the model (its optimiser and scalers), planner, explorer, replay buffer, every
    seed's random streams and the episodes so far; the simulator is not in it, as every episode resets it.
    `key` says which run it belongs to (bench: the configuration's hash and the code's revision): a file with
    another key is ignored, and so is one that cannot be read, with a warning; the run then starts over.
    """

    path: Path
    key: str

    def load(self) -> dict | None:
        """The state saved last, or None when there is none for this key."""
        if not self.path.exists():
            return None
        try:
            with open(self.path, "rb") as f:
                state = pickle.load(f)
        except Exception as err:  # noqa: BLE001  a damaged file costs the episodes it held, nothing more
            print(f"checkpoint {self.path} cannot be read ({type(err).__name__}: {err}); the run starts over",
                  file=sys.stderr)
            return None
        return state if isinstance(state, dict) and state.get("key") == self.key else None

    def save(self, state: dict) -> bool:
        """Write `state` (with the key), replacing the last one only once the new one is whole on disk; False, with
        a warning, when it cannot be pickled (a plugin's model holding, say, an open handle): the run goes on
        without checkpoints."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        part = self.path.with_name(self.path.name + ".part")
        try:
            with open(part, "wb") as f:
                pickle.dump({**state, "key": self.key}, f, protocol=pickle.HIGHEST_PROTOCOL)
        except (pickle.PicklingError, TypeError, AttributeError) as err:
            part.unlink(missing_ok=True)
            print(f"checkpoint {self.path}: the loop's state cannot be pickled ({err}); this run keeps none",
                  file=sys.stderr)
            return False
        os.replace(part, self.path)
        return True

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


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
    streams = seed_streams(config.seeds, device)
    n_seeds = len(streams)
    horizon = task.horizon if config.episode_steps is None else config.episode_steps
    model = build_model(config, task, [s.model for s in streams])
    planner = planner_class(config.planner.name)(task, model, config.planner, [s.planner for s in streams])
    explorer = Explorer(task, model, config.planner, [s.coin for s in streams], [s.candidates for s in streams])
    buffer = ReplayBuffer(n_seeds, config.buffer_size, task.obs_dim, task.act_dim, device=device)
    step_observers = [o for o in observers if getattr(o, "wants_steps", False)]
    result = CellResult(seeds=config.seeds, returns=np.zeros((config.episodes, n_seeds)))
    first = 0
    saved = checkpoint.load() if checkpoint is not None else None
    if saved is not None:
        first = saved["episodes"]
        streams, model, planner, explorer, buffer, result = (
            saved[k] for k in ("streams", "model", "planner", "explorer", "buffer", "result"))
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
        obs = sim.reset([s.reset for s in streams])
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
        event = EpisodeEvent(episode=episode, returns=returns.copy(), diagnostics=diagnostics, timing=dict(clock))
        if checkpoint is not None and episode + 1 < config.episodes:
            state = {"episodes": episode + 1, "streams": streams, "model": model, "planner": planner,
                     "explorer": explorer, "buffer": buffer, "result": result}
            checkpoint = checkpoint if checkpoint.save(state) else None
        for observer in observers:
            observer.on_episode(event)
    return result
