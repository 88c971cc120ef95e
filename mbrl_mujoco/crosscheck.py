"""The engine cross-check: the same task models on MuJoCo and on PyBullet, from the same states, same actions.

For one task, `compare_engines` measures three things:

- one-step disagreement: along MuJoCo trajectories under uniformly random actions (from the task's reset
  distribution), PyBullet is set to each visited state (qpos, qvel and sensordata) and stepped once under the same
  action; |PyBullet observation − MuJoCo observation| per named dimension, median and 95th percentile;
- n-step disagreement (default 20, the planner's horizon): the same from the start of each 20-step stretch of
  those trajectories, PyBullet running open loop under MuJoCo's actions;
- random-policy returns: each engine runs episodes of the task's horizon from the same reset states under the same
  random actions, summing the paper's reward `task.reward(obs_t, a_t)`; median, mean and standard deviation.

Everything is drawn from explicit generators seeded by `seed`, so a cross-check is reproducible.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

# numpy, torch and the simulators are imported in the functions: `mbrl-mujoco crosscheck --help` reads
# CrosscheckConfig's defaults, and parsing the command line imports no numerical library.
if TYPE_CHECKING:
    import numpy as np

    from mbrl_mujoco.tasks import Task


@dataclass(frozen=True)
class CrosscheckConfig:
    """How much a cross-check samples."""

    n_states: int = 16
    """Trajectories (copies) per engine for the disagreement measurements."""
    n_stretches: int = 2
    """Stretches of `steps` control steps per trajectory: each trajectory is n_stretches × steps long."""
    steps: int = 20
    """Length of the open-loop comparison (the paper's planning horizon)."""
    episodes: int = 5
    """Random-policy episodes per engine, each of the task's horizon."""
    seed: int = 0

    def __post_init__(self):
        for name in ("n_states", "n_stretches", "steps", "episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")


def _generators(seed: int, stream: int, n: int) -> list[np.random.Generator]:
    """`n` independent generators for one purpose (`stream`); the same call gives the same generators."""
    import numpy as np

    return [np.random.default_rng(s) for s in np.random.SeedSequence([seed, stream]).spawn(n)]


def _random_actions(task: Task, rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    return rng.uniform(task.act_low, task.act_high, size=(*shape, task.act_dim))


def _summary(values: np.ndarray) -> dict[str, float]:
    import numpy as np

    return {"median": float(np.median(values)), "p95": float(np.percentile(values, 95))}


def disagreement(task: Task, config: CrosscheckConfig = CrosscheckConfig(), *, backend: str = "pybullet") -> dict:
    """One-step and `config.steps`-step observation disagreement of `backend` against MuJoCo, per named dimension:
    `{"one_step": {name: {"median", "p95"}}, "multi_step": {...}, "n_one_step": int, "n_multi_step": int}`."""
    import numpy as np

    from mbrl_mujoco.sim import make_sim  # mujoco: not at the top, which `crosscheck --help` imports

    n, steps, length = config.n_states, config.steps, config.n_stretches * config.steps
    with make_sim(task, n, "mujoco") as mujoco_sim, make_sim(task, 1, backend) as other:
        mujoco_sim.reset(_generators(config.seed, 0, n))
        actions = _random_actions(task, np.random.default_rng([config.seed, 1]), (n, length))
        states = np.empty((n, length, other.nstate))  # MuJoCo's visited states, as the other engine's state rows
        observations = np.empty((n, length, task.obs_dim))  # MuJoCo's observation after each step
        layout = mujoco_sim.layout
        for t in range(length):
            rows = mujoco_sim.get_state()
            for i, row in enumerate(rows):
                states[i, t] = other.state_row(row[layout.qpos], row[layout.qvel], row[layout.sensordata])
            observations[:, t] = mujoco_sim.step(actions[:, t])

        one = other.rollout(states.reshape(n * length, -1), actions.reshape(n * length, 1, -1))[:, 0]
        one_diff = np.abs(one - observations.reshape(n * length, -1))
        starts = np.arange(0, length, steps)
        multi = other.rollout(
            states[:, starts].reshape(n * len(starts), -1),
            np.stack([actions[:, s : s + steps] for s in starts], axis=1).reshape(n * len(starts), steps, -1),
        )[:, -1]
        multi_diff = np.abs(multi - observations[:, starts + steps - 1].reshape(n * len(starts), -1))
    return {
        "one_step": {name: _summary(one_diff[:, k]) for k, name in enumerate(task.obs_names)},
        "multi_step": {name: _summary(multi_diff[:, k]) for k, name in enumerate(task.obs_names)},
        "n_one_step": int(one_diff.shape[0]),
        "n_multi_step": int(multi_diff.shape[0]),
    }


def random_returns(task: Task, backend: str, *, episodes: int, seed: int) -> np.ndarray:
    """Returns `(episodes)` of uniformly random policies on `backend`: the sum over the task's horizon of the
    paper's reward r(obs_t, a_t), every episode from its own reset state. The same (episodes, seed) give every
    backend the same reset draws and the same actions."""
    import numpy as np
    import torch

    from mbrl_mujoco.sim import make_sim

    with make_sim(task, episodes, backend) as sim:
        obs = sim.reset(_generators(seed, 2, episodes))
        actions = _random_actions(task, np.random.default_rng([seed, 3]), (task.horizon, episodes))
        total = np.zeros(episodes)
        for t in range(task.horizon):
            reward = task.reward(torch.as_tensor(obs), torch.as_tensor(actions[t]))
            total += reward.numpy()
            obs = sim.step(actions[t])
    return total


def compare_engines(task: Task, config: CrosscheckConfig = CrosscheckConfig(), *, backend: str = "pybullet") -> dict:
    """The full cross-check of `task` (see the module docstring), as a JSON-ready dict."""
    import numpy as np

    result = {"task": task.name, "reference": "mujoco", "backend": backend, "config": asdict(config), "steps": config.steps}
    result |= disagreement(task, config, backend=backend)
    result["returns"] = {}
    for engine in ("mujoco", backend):
        values = random_returns(task, engine, episodes=config.episodes, seed=config.seed)
        result["returns"][engine] = {
            "median": float(np.median(values)),
            "mean": float(values.mean()),
            "std": float(values.std(ddof=1)) if len(values) > 1 else 0.0,
            "values": values.tolist(),
        }
    result["horizon"] = task.horizon
    return result
