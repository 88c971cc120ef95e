"""The MuJoCo backend: S MjData copies of a task stepped together, and mujoco's native batched rollout.

State vectors. A copy's state is the row `[physics | warmstart | sensordata]`:

| block        | size                                   | what it is                                                 |
| ------------ | -------------------------------------- | ---------------------------------------------------------- |
| `physics`    | `mj_stateSize(m, mjSTATE_FULLPHYSICS)` | `mj_getState(..., mjSTATE_FULLPHYSICS)`: time, qpos, qvel, act, ... |
| `warmstart`  | `nv`                                   | `qacc_warmstart`, where the constraint solver starts        |
| `sensordata` | `nsensordata`                          | the sensor readings the observation was built from          |

FULLPHYSICS alone does not make a step reproducible, for two reasons that this layout fixes:
- the constraint solver starts from `qacc_warmstart`, which `mj_step` carries from step to step; on tasks with
  contacts or limits a state restored without it steps to a (slightly) different result. mujoco's rollout accepts
  it as `initial_warmstart`, so a rollout from a state read here continues the copy's trajectory bit for bit.
- after `mj_step` the sensors hold what they read during the last physics step, i.e. before its integration (as
  gymnasium's MuJoCo environments, whose observations read `data` after `mj_step`, also see them). That value is
  not a function of the new qpos/qvel, and for acceleration-stage sensors (constraint forces) it depends on the
  action, so it cannot be recomputed by `mj_forward`; it is carried in the state instead.

Actions are validated before anything is touched (shape, finiteness), then clipped to the task's action box, as
the paper's planner assumes: a rejected call leaves every copy as it was.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import mujoco
import numpy as np
import torch
from mujoco import rollout as mj_rollout

from mbrl_mujoco.sim.base import BatchedSim
from mbrl_mujoco.tasks import Task

_FULLPHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS
_TIME = int(mujoco.mjtState.mjSTATE_TIME)
_QPOS = int(mujoco.mjtState.mjSTATE_QPOS)
_QVEL = int(mujoco.mjtState.mjSTATE_QVEL)


@dataclass(frozen=True)
class StateLayout:
    """Where each block of a state row lies (see the module docstring), and where qpos and qvel lie in `physics`."""

    physics: slice
    warmstart: slice
    sensordata: slice
    qpos: slice
    """qpos within the physics block (which starts the row, so also within the row)."""
    qvel: slice
    size: int

    @classmethod
    def of(cls, model: mujoco.MjModel) -> StateLayout:
        n_physics = mujoco.mj_stateSize(model, _FULLPHYSICS)
        # mj_getState writes components in the order of their bits: time, qpos, qvel, ...
        qpos_at = mujoco.mj_stateSize(model, _TIME)
        qvel_at = mujoco.mj_stateSize(model, _TIME | _QPOS)
        warm_end = n_physics + model.nv
        return cls(
            physics=slice(0, n_physics),
            warmstart=slice(n_physics, warm_end),
            sensordata=slice(warm_end, warm_end + model.nsensordata),
            qpos=slice(qpos_at, qpos_at + model.nq),
            qvel=slice(qvel_at, qvel_at + model.nv),
            size=warm_end + model.nsensordata,
        )


def default_threads() -> int:
    """The rollout thread pool's default size: torch's intra-op thread count, the one CPU budget per process that
    `run --threads` and the grid's workers set (so parallel cells do not oversubscribe the cores)."""
    return torch.get_num_threads()


class MujocoSim(BatchedSim):
    """S copies of `task` on MuJoCo. `nthread` sizes the thread pool of `rollout()` (default: torch's thread count).

    `step()` advances each copy by `task.frame_skip` calls of `mj_step` on its own MjData and then applies
    `task.post_step` (the pendulum's speed clip) where the task has one. `rollout()` runs mujoco's native batched
    rollout on separate MjData (one per thread), so the copies are untouched; it equals `_rollout_reference`, a plain
    Python `mj_step` loop, exactly.

    Why step() is a Python loop over MjData and not one native call: the loop keeps every copy's warm start (a
    rollout call does not return it, so it could not continue a contact-rich trajectory exactly), and the loop
    runs at S = 5 seeds, where a batched call buys nothing (`benchmarks/sim_throughput.py` measures both).
    One difference from a plain loop: if MuJoCo raises a warning inside `rollout()` (a diverging simulation), the
    native rollout freezes that sequence at its last state, where `mj_step` would reset the data and go on.
    """

    def __init__(self, task: Task, n_copies: int, *, nthread: int | None = None):
        super().__init__(task, n_copies)
        self.model = task.model
        self.layout = StateLayout.of(self.model)
        self.nstate = self.layout.size
        self._frame_skip = int(task.frame_skip)
        self._dt = float(task.dt)
        self._data = [mujoco.MjData(self.model) for _ in range(n_copies)]
        for data in self._data:
            mujoco.mj_forward(self.model, data)
        self.nthread = default_threads() if nthread is None else int(nthread)
        if self.nthread < 1:
            raise ValueError(f"nthread must be at least 1, got {self.nthread}")
        self._constraint_free = _constraint_free(self.model)
        self._pool = None  # the rollout thread pool and its per-thread MjData, made on first use
        self._pool_data: list[mujoco.MjData] = []

    # ---------------------------------------------------------------- the S copies

    def reset(self, rngs: Sequence[np.random.Generator], episode: int | None = None) -> np.ndarray:
        if len(rngs) != self.n_copies:
            raise ValueError(f"reset needs one generator per copy ({self.n_copies}), got {len(rngs)}")
        starts = [self.task.reset_state(rng) for rng in rngs]  # drawn first, so a failing draw changes nothing
        for data, (qpos, qvel) in zip(self._data, starts):
            mujoco.mj_resetData(self.model, data)
            data.qpos[:] = qpos
            data.qvel[:] = qvel
            mujoco.mj_forward(self.model, data)  # sensors and kinematics of the initial state
        return self.observation()

    def step(self, actions: np.ndarray) -> np.ndarray:
        actions = self.check_actions(actions, (self.n_copies,))
        post_step = self.task.post_step
        for data, action in zip(self._data, actions):
            data.ctrl[:] = action
            mujoco.mj_step(self.model, data, nstep=self._frame_skip)
            if post_step is not None:
                post_step(data.qpos, data.qvel, self._dt)
        return self.observation()

    def observation(self) -> np.ndarray:
        return self.observe_copies(self._data)

    def get_state(self) -> np.ndarray:
        states = np.empty((self.n_copies, self.nstate))
        for row, data in zip(states, self._data):
            self._read_state(data, row)
        return states

    def set_state(self, states: np.ndarray) -> np.ndarray:
        states = self.check_states(states, (self.n_copies,))
        for row, data in zip(states, self._data):
            self._write_state(data, row)
        return self.observation()

    # ---------------------------------------------------------------- batched rollout

    def rollout(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Observations `(B × H × obs_dim)` after each control step from state rows `states (B × nstate)` (as
        `get_state()` gives them) under `actions (B × H × act_dim)`, clipped to the box; the copies are untouched."""
        states, actions = self.check_rollout(states, actions)
        batch, horizon = actions.shape[:2]
        if batch == 0 or horizon == 0:
            return np.empty((batch, horizon, self.task.obs_dim))
        if self.task.post_step is not None and not self._constraint_free:
            # Chained rollouts restart the solver's warm start at every control step, which only a model without
            # constraint rows ignores; no task needs this today, so it takes the exact slow path.
            return self._rollout_reference(states, actions)

        pool, pool_data = self._rollout_pool()
        layout = self.layout
        physics = np.ascontiguousarray(states[:, layout.physics])
        warmstart = np.ascontiguousarray(states[:, layout.warmstart])
        fs = self._frame_skip
        if self.task.post_step is None:
            # One call: each control repeated frame_skip times; keep the state after every control step's last one.
            control = np.repeat(actions, fs, axis=1)
            out_state, out_sensor = pool.rollout(
                self.model, pool_data, physics, control, initial_warmstart=warmstart, nstep=horizon * fs
            )
            qpos = out_state[:, fs - 1 :: fs, layout.qpos]
            qvel = out_state[:, fs - 1 :: fs, layout.qvel]
            sensordata = out_sensor[:, fs - 1 :: fs]
        else:
            # The correction between control steps is not physics, so roll out one control step at a time (still
            # batched over B) and apply it to the returned states. Exact here: the model has no constraints, so the
            # solver's warm start, which rollout does not return, plays no part.
            qpos = np.empty((batch, horizon, self.model.nq))
            qvel = np.empty((batch, horizon, self.model.nv))
            sensordata = np.empty((batch, horizon, self.model.nsensordata))
            for t in range(horizon):
                out_state, out_sensor = pool.rollout(
                    self.model, pool_data, physics, np.repeat(actions[:, t : t + 1], fs, axis=1),
                    initial_warmstart=warmstart, nstep=fs,
                )
                physics = np.ascontiguousarray(out_state[:, -1])
                self.task.post_step(physics[:, layout.qpos], physics[:, layout.qvel], self._dt)
                qpos[:, t], qvel[:, t], sensordata[:, t] = physics[:, layout.qpos], physics[:, layout.qvel], out_sensor[:, -1]
                warmstart = None
        return np.asarray(self.task.observation(qpos, qvel, sensordata), dtype=np.float64)

    def _rollout_reference(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """The obvious implementation of `rollout` (one MjData, a Python loop of `mj_step`), to test it against."""
        data = mujoco.MjData(self.model)
        batch, horizon = actions.shape[:2]
        observations = np.empty((batch, horizon, self.task.obs_dim))
        for b in range(batch):
            self._write_state(data, states[b])
            for t in range(horizon):
                data.ctrl[:] = actions[b, t]
                for _ in range(self._frame_skip):
                    mujoco.mj_step(self.model, data)
                if self.task.post_step is not None:
                    self.task.post_step(data.qpos, data.qvel, self._dt)
                observations[b, t] = self.task.observation(data.qpos, data.qvel, data.sensordata)
        return observations

    def __getstate__(self) -> dict:
        """Pickled without the rollout thread pool and its scratch data (for a process that is sent the oracle's
        simulator): every rollout sets their state anew, and they are made again on first use."""
        return {**self.__dict__, "_pool": None, "_pool_data": []}

    def close(self) -> None:
        """Stop the rollout thread pool (it is restarted if `rollout()` is called again)."""
        if self._pool is not None:
            self._pool.close()
            self._pool, self._pool_data = None, []

    # ---------------------------------------------------------------- helpers

    def _read_state(self, data: mujoco.MjData, row: np.ndarray) -> None:
        physics = np.empty(self.layout.physics.stop)
        mujoco.mj_getState(self.model, data, physics, _FULLPHYSICS)
        row[self.layout.physics] = physics
        row[self.layout.warmstart] = data.qacc_warmstart
        row[self.layout.sensordata] = data.sensordata

    def _write_state(self, data: mujoco.MjData, row: np.ndarray) -> None:
        mujoco.mj_setState(self.model, data, np.ascontiguousarray(row[self.layout.physics]), _FULLPHYSICS)
        data.qacc_warmstart[:] = row[self.layout.warmstart]
        # Kinematics of the restored state (for rendering); mj_forward neither integrates nor touches the warm
        # start, and the sensors are then put back to what step() had left, since they lag the state by one step.
        mujoco.mj_forward(self.model, data)
        data.sensordata[:] = row[self.layout.sensordata]

    def _rollout_pool(self) -> tuple[mj_rollout.Rollout, list[mujoco.MjData]]:
        if self._pool is None:
            self._pool = mj_rollout.Rollout(nthread=self.nthread if self.nthread > 1 else 0)
            self._pool_data = [mujoco.MjData(self.model) for _ in range(self.nthread)]
        return self._pool, self._pool_data


def _constraint_free(model: mujoco.MjModel) -> bool:
    """Whether the model can never produce a constraint row (no contacts, limits, equalities or friction loss),
    so that the solver's warm start cannot matter."""
    disabled = model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    if disabled:
        return True
    # conservative: any two geoms whose bitmasks match (MuJoCo also filters parent-child pairs and excludes)
    contype, conaffinity = model.geom_contype, model.geom_conaffinity
    collides = bool(((contype[:, None] & conaffinity[None, :]) | (contype[None, :] & conaffinity[:, None])).any())
    return not (
        collides
        or model.jnt_limited.any()
        or model.tendon_limited.any()
        or model.neq > 0
        or model.dof_frictionloss.any()
        or model.tendon_frictionloss.any()
    )
