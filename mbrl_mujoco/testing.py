"""What every model and every task must satisfy, as checks a plugin package can run in its own CI:

    from mbrl_mujoco.testing import check_model, check_task
    check_model("mypkg.ridge:Ridge")          # raises AssertionError saying which promise is broken
    check_task("mypkg.point_mass:PointMass")  # a task: a built-in name (variant=..., options), a plugin, module:Class

`tests/test_contracts.py` runs them over every registered model and task. The model checks, on a task's
dimensions with made-up data in float64 (so that equalities are exact up to summation order):
- `fit` returns a FitReport of arrays `(S,)` or `(S × E)`, never infinite (NaN where a model measures nothing,
  the GP's validation loss);
- `predict` returns a Prediction whose mean is `(S × B × out_dim)` in the model's dtype and device, and whose
  variances are None or the same shape, finite and non-negative; for a deterministic model (two calls agree;
  MC dropout's do not) `variance=False` gives the same mean;
- bad input is refused with ValueError: queries or data of the wrong shape, NaN, no rows;
- seed independence: seed k fitted and queried beside other seeds predicts what it predicts alone;
- warm start: a second fit on more data continues from the first, and gives a usable model.
A model that predicts only from the simulator's state (`predicts_from_state`, the oracle) is checked through
`observe_state` and `imagine` instead of `predict`.

The task checks, on short episodes of random actions in the MuJoCo simulator:
- metadata: a name, positive integer `frame_skip`, `horizon` and `episodes`, a positive finite `dt`;
- actions: at least one, a finite box with low < high in every dimension (an MJCF actuator without
  `ctrlrange` gives low = high = 0);
- the observation layout: `obs_names` unique identifiers, each `task.obs.<name>` its own index, as many as the
  nearest "## Observation (N)" docstring heading says (from the task's class up to the one that sets them);
- observations: a float64 ndarray `(obs_dim,)` for one state, `(S × obs_dim)` for S stacked states equal to each
  state's own, finite along the episodes;
- resets: `reset_state` gives finite `(nq,)`, `(nv,)`, the same for the same seed and different ones for
  different seeds (drawn from the generator passed, no other randomness), so the same seeds and actions give the
  same episodes and other seeds other ones;
- the reward, on the episodes' observations and on perturbed ones (a model's predictions are off the
  simulator's manifold): `reward_terms` a non-empty dict of finite terms shaped like the batch, summing to
  `reward`; the batched reward `(2 × T × S)`, as the planner calls it, equal to the reward of each sample alone
  (a 0-d tensor, as the loop and the gymnasium environment read it); float64 in, float64 out, and float32 (a
  float32 model's predictions) close to it in float32; the inputs left unchanged.
"""

from __future__ import annotations

import re

import numpy as np
import torch

from mbrl_mujoco.models import DynamicsModel, FitReport, Prediction
from mbrl_mujoco.profiles import resolve_config

SEEDS = (0, 1, 2)
ROWS = 48


def build(name: str, seeds=SEEDS, *, env: str = "pendulum") -> tuple[DynamicsModel, object]:
    """Model `name` for `env` on the quick profile in float64, one generator per seed (each from its seed alone)."""
    from mbrl_mujoco.loop import build_model
    from mbrl_mujoco.seeding import seed_streams
    from mbrl_mujoco.tasks import get_task

    config = resolve_config(env, name, profile="quick", seeds=seeds, overrides={"dtype": "float64"})
    task = get_task(env, **config.task_options)
    return build_model(config, task, [s.model for s in seed_streams(config.seeds)]), task


def data(model: DynamicsModel, seeds=SEEDS, rows: int = ROWS) -> tuple[torch.Tensor, torch.Tensor]:
    """Inputs and smooth targets `(S × rows × dim)`, seed k's drawn from its own stream (so alone or beside others
    it gets the same data)."""
    weights = np.random.default_rng(7).normal(size=(model.in_dim, model.out_dim))
    xs, ys = [], []
    for seed in seeds:
        rng = np.random.default_rng(1000 + seed)
        xs.append(rng.uniform(-1, 1, (rows, model.in_dim)))
        ys.append(0.1 * np.sin(xs[-1] @ weights) + 0.01 * rng.normal(size=(rows, model.out_dim)))
    return tuple(torch.as_tensor(np.stack(a), dtype=model.dtype) for a in (xs, ys))


def _check_report(report: FitReport, n_seeds: int, what: str) -> None:
    assert isinstance(report, FitReport), f"{what}: fit must return a FitReport, got {type(report).__name__}"
    for field in ("epochs", "train_loss", "val_loss"):
        value = np.asarray(getattr(report, field))
        assert value.shape[:1] == (n_seeds,) and value.ndim in (1, 2), (
            f"{what}: FitReport.{field} must be (S,) or (S × E) with S = {n_seeds}, got shape {value.shape}")
        assert not np.isinf(value).any(), f"{what}: FitReport.{field} is infinite (NaN for not measured): {value}"


def _check_prediction(pred: Prediction, model: DynamicsModel, rows: int, what: str) -> None:
    shape = (model.n_seeds, rows, model.out_dim)
    assert isinstance(pred, Prediction), f"{what}: predict must return a Prediction, got {type(pred).__name__}"
    assert tuple(pred.mean.shape) == shape, f"{what}: the mean must be {shape}, got {tuple(pred.mean.shape)}"
    assert pred.mean.dtype == model.dtype and pred.mean.device.type == model.device.type, (
        f"{what}: the mean must be {model.dtype} on {model.device}, got {pred.mean.dtype} on {pred.mean.device}")
    assert torch.isfinite(pred.mean).all(), f"{what}: the mean is not finite"
    for name in ("epistemic", "aleatoric"):
        value = getattr(pred, name)
        if value is not None:
            assert tuple(value.shape) == shape, f"{what}: {name} must be None or {shape}, got {tuple(value.shape)}"
            assert torch.isfinite(value).all() and (value >= 0).all(), f"{what}: {name} must be finite and ≥ 0"


def _refuses(call, what: str, case: str) -> None:
    try:
        call()
    except ValueError:
        return
    except Exception as err:  # noqa: BLE001  any other failure is the broken promise
        raise AssertionError(f"{what}: {case} must raise ValueError, not {type(err).__name__}: {err}") from err
    raise AssertionError(f"{what}: {case} must raise ValueError")


def check_model(name: str, *, env: str = "pendulum") -> None:
    """Run every check on model `name` (a registered name or `module:Class`); AssertionError names the one broken."""
    model, task = build(name, env=env)
    what = f"model {name!r}"
    if model.predicts_from_state:
        _check_state_model(model, task, what)
        return
    x, y = data(model)
    _refuses(lambda: model.fit(x[:, :0], y[:, :0]), what, "fit on no rows")
    _refuses(lambda: model.fit(x[..., :-1], y), what, "fit on inputs of the wrong width")
    _refuses(lambda: model.fit(x, y[:, :-1]), what, "fit on fewer targets than inputs")
    bad = x.clone()
    bad[0, 0, 0] = float("nan")
    _refuses(lambda: model.fit(bad, y), what, "fit on NaN inputs")
    _check_report(model.fit(x, y), model.n_seeds, what)
    queries = data(model, rows=7)[0]
    pred = model.predict(queries)
    _check_prediction(pred, model, 7, what)
    if torch.equal(model.predict(queries).mean, pred.mean):  # deterministic
        torch.testing.assert_close(model.predict(queries, variance=False).mean, pred.mean, rtol=1e-9, atol=1e-12,
                                   msg=lambda m: f"{what}: variance=False changed the mean: {m}")
    _refuses(lambda: model.predict(queries[..., :-1]), what, "predict on queries of the wrong width")
    _refuses(lambda: model.predict(queries[:1]), what, "predict on queries of another seed count")
    nan = queries.clone()
    nan[0, 0, 0] = float("nan")
    _refuses(lambda: model.predict(nan), what, "predict on NaN queries")

    alone, _ = build(name, seeds=(SEEDS[1],), env=env)
    alone.fit(*data(alone, seeds=(SEEDS[1],)))
    torch.testing.assert_close(alone.predict(queries[1:2]).mean, pred.mean[1:2], rtol=1e-6, atol=1e-9,
                               msg=lambda m: f"{what}: seed {SEEDS[1]} alone predicts otherwise than beside others: {m}")

    more = [torch.cat([a, b], dim=1) for a, b in zip((x, y), data(model, rows=16))]
    _check_report(model.fit(*more), model.n_seeds, f"{what} (second fit)")
    _check_prediction(model.predict(queries), model, 7, f"{what} (after a second fit)")


def _check_state_model(model: DynamicsModel, task, what: str) -> None:
    from mbrl_mujoco.seeding import seed_streams
    from mbrl_mujoco.sim import make_sim

    with make_sim(task, model.n_seeds, "mujoco") as sim:
        obs = torch.as_tensor(sim.reset([s.reset for s in seed_streams(SEEDS)]), dtype=model.dtype)
        state = sim.get_state()
    actions = torch.zeros(model.n_seeds, 4, 3, task.act_dim, dtype=model.dtype)
    _refuses(lambda: model.observe_state(state[:1]), what, "a state of another seed count")
    model.observe_state(state)
    imagined = model.imagine(obs, actions)
    assert tuple(imagined.shape) == (model.n_seeds, 4, 3, model.out_dim), f"{what}: imagine's shape {imagined.shape}"
    assert imagined.dtype == model.dtype and torch.isfinite(imagined).all(), f"{what}: imagine must be finite {model.dtype}"


TASK_SEEDS = (0, 1, 2)
TASK_STEPS = 20


def check_task(name: str, **options) -> None:
    """Run every check on task `name` (a built-in name, a plugin's or `module:Class`) built with `options`
    (`variant="paper"`, constructor options); AssertionError names the one broken."""
    from mbrl_mujoco.tasks import get_task

    task = get_task(name, **options)
    what = f"task {name!r}" + "".join(f", {key}={value!r}" for key, value in options.items())

    assert isinstance(task.name, str) and task.name, f"{what}: name must be a non-empty string, got {task.name!r}"
    for field in ("frame_skip", "horizon", "episodes"):
        value = getattr(task, field)
        assert isinstance(value, (int, np.integer)) and value > 0, (
            f"{what}: {field} must be a positive int, got {value!r}")
    assert np.isfinite(task.dt) and task.dt > 0, f"{what}: dt = timestep × frame_skip must be positive, got {task.dt}"

    low, high = np.asarray(task.act_low), np.asarray(task.act_high)
    assert task.act_dim >= 1 and low.shape == high.shape == (task.act_dim,), (
        f"{what}: the action box must be two ({task.act_dim},) arrays, got {low.shape} and {high.shape}")
    assert np.isfinite(low).all() and np.isfinite(high).all() and (low < high).all(), (
        f"{what}: the action box must be finite with low < high (set the actuators' ctrlrange), got {low}, {high}")

    names = task.obs_names
    assert isinstance(names, tuple) and names, f"{what}: obs_names must be a non-empty tuple, got {names!r}"
    for i, entry in enumerate(names):
        assert isinstance(entry, str) and entry.isidentifier() and not entry.startswith("_"), (
            f"{what}: obs_names[{i}] = {entry!r} must be an identifier not starting with '_' (read as task.obs.<name>)")
        index = getattr(task.obs, entry)
        assert index == i, f"{what}: task.obs.{entry} must be {i}, its index, got {index!r}"
    # The nearest docstring table, from the task's class up to the class that sets obs_names: a subclass may
    # document its own reading of inherited names, but a parent's table does not describe names set below it.
    mro = type(task).__mro__
    for cls in mro[:1 + next(i for i, cls in enumerate(mro) if "obs_names" in vars(cls))]:
        heading = re.search(r"^\s*## Observation \((\d+)\)", vars(cls).get("__doc__") or "", re.MULTILINE)
        if heading:
            assert int(heading[1]) == task.obs_dim, (
                f"{what}: {cls.__name__}'s docstring documents {heading[1]} observations, obs_names has {task.obs_dim}")
            break

    obs, actions = _check_episodes(task, what)
    _check_reward(task, obs, actions, what)


def _check_episodes(task, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Observations `(T+1 × S × obs_dim)` of TASK_SEEDS along `actions (T × S × act_dim)` uniform in the box, after
    checking resets, observations and that a second run repeats the first exactly."""
    import mujoco

    from mbrl_mujoco.sim import MujocoSim

    model = task.model
    singles = []
    for seed in TASK_SEEDS:
        qpos, qvel = task.reset_state(np.random.default_rng(seed))
        again = task.reset_state(np.random.default_rng(seed))
        assert np.shape(qpos) == (model.nq,) and np.shape(qvel) == (model.nv,), (
            f"{what}: reset_state must give qpos ({model.nq},) and qvel ({model.nv},), "
            f"got {np.shape(qpos)} and {np.shape(qvel)}")
        assert np.isfinite(qpos).all() and np.isfinite(qvel).all(), f"{what}: reset_state gave a non-finite state"
        assert np.array_equal(qpos, again[0]) and np.array_equal(qvel, again[1]), (
            f"{what}: reset_state must give the same state for the same seed (draw only from the generator passed)")
        if singles:  # the seeds differ: a reset that ignores its generator gives every seed one episode
            other = task.reset_state(np.random.default_rng(TASK_SEEDS[0]))
            assert not (np.array_equal(qpos, other[0]) and np.array_equal(qvel, other[1])), (
                f"{what}: reset_state gives seeds {TASK_SEEDS[0]} and {seed} the same state: it must draw its "
                f"reset noise from the generator passed")
        data = mujoco.MjData(model)
        data.qpos[:], data.qvel[:] = qpos, qvel
        mujoco.mj_forward(model, data)
        one = task.observation(data.qpos.copy(), data.qvel.copy(), data.sensordata.copy())
        assert isinstance(one, np.ndarray) and one.dtype == np.float64, (
            f"{what}: observation must be a float64 ndarray, got {type(one).__name__} {getattr(one, 'dtype', '')}")
        assert one.shape == (task.obs_dim,), (
            f"{what}: observation must be (obs_dim,) = ({task.obs_dim},) (one per obs_names entry), got {one.shape}")
        singles.append((one, data))
    stacked = task.observation(*(np.stack([getattr(data, f) for _, data in singles])
                                 for f in ("qpos", "qvel", "sensordata")))
    shape = (len(TASK_SEEDS), task.obs_dim)
    assert np.shape(stacked) == shape, f"{what}: observation of stacked states must be {shape}, got {np.shape(stacked)}"
    np.testing.assert_allclose(stacked, np.stack([one for one, _ in singles]), rtol=1e-12, atol=1e-12,
                               err_msg=f"{what}: the observation of stacked states must be each state's own")

    rng = np.random.default_rng(3)
    actions = rng.uniform(task.act_low, task.act_high, (TASK_STEPS, len(TASK_SEEDS), task.act_dim))
    runs = []
    for _ in range(2):
        with MujocoSim(task, len(TASK_SEEDS), nthread=1) as sim:
            episode = [sim.reset([np.random.default_rng(seed) for seed in TASK_SEEDS])]
            episode += [sim.step(action) for action in actions]
        runs.append(np.stack(episode))
    obs = runs[0]
    np.testing.assert_array_equal(obs[0], stacked,
                                  err_msg=f"{what}: the simulator's reset must observe reset_state's state")
    assert np.isfinite(obs).all(), f"{what}: observations along {TASK_STEPS} random steps are not finite"
    np.testing.assert_array_equal(runs[1], obs,
                                  err_msg=f"{what}: the same seeds and actions must give the same episode")
    return obs, actions


def _check_reward(task, obs: np.ndarray, actions: np.ndarray, what: str) -> None:
    """`obs (T+1 × S × obs_dim)`, `actions (T × S × act_dim)` from `_check_episodes`."""
    rng = np.random.default_rng(4)
    perturbed = obs[:-1] + 0.1 * (1 + np.abs(obs[:-1])) * rng.normal(size=obs[:-1].shape)
    states = torch.as_tensor(np.stack([obs[:-1], perturbed]))  # (2 × T × S × obs_dim): the planner's (S × N × H)
    acts = torch.as_tensor(np.stack([actions, rng.uniform(task.act_low, task.act_high, actions.shape)]))
    batch = tuple(states.shape[:-1])
    before = states.clone(), acts.clone()

    terms = task.reward_terms(states, acts)
    assert isinstance(terms, dict) and terms, f"{what}: reward_terms must be a non-empty dict, got {terms!r}"
    for term, value in terms.items():
        assert isinstance(term, str) and isinstance(value, torch.Tensor), (
            f"{what}: reward_terms must map names to tensors, got {term!r}: {type(value).__name__}")
        assert tuple(value.shape) == batch and value.dtype == torch.float64, (
            f"{what}: reward_terms[{term!r}] must be float64 {batch} for float64 obs {tuple(states.shape)}, "
            f"got {value.dtype} {tuple(value.shape)}")
        assert torch.isfinite(value).all(), f"{what}: reward_terms[{term!r}] is not finite"
    reward = task.reward(states, acts)
    assert isinstance(reward, torch.Tensor) and tuple(reward.shape) == batch and reward.dtype == torch.float64, (
        f"{what}: reward must be float64 {batch}, got {getattr(reward, 'dtype', type(reward).__name__)} "
        f"{tuple(getattr(reward, 'shape', ()))}")
    torch.testing.assert_close(sum(terms.values()), reward, rtol=1e-12, atol=1e-12,
                               msg=lambda m: f"{what}: the reward terms must sum to the reward: {m}")
    assert torch.equal(states, before[0]) and torch.equal(acts, before[1]), f"{what}: the reward changed its inputs"

    flat_states, flat_acts = states.reshape(-1, states.shape[-1]), acts.reshape(-1, acts.shape[-1])
    alone = []
    for s, a in zip(flat_states, flat_acts):
        one = task.reward(s, a)
        assert tuple(one.shape) == (), f"{what}: the reward of one sample must be 0-d, got {tuple(one.shape)}"
        alone.append(one)
    torch.testing.assert_close(reward.reshape(-1), torch.stack(alone), rtol=1e-12, atol=1e-12,
                               msg=lambda m: f"{what}: the batched reward must be each sample's alone: {m}")

    single = task.reward(states.float(), acts.float())
    assert single.dtype == torch.float32, f"{what}: reward must keep float32 inputs' dtype, got {single.dtype}"
    torch.testing.assert_close(single.double(), reward, rtol=1e-4, atol=1e-4,
                               msg=lambda m: f"{what}: the float32 reward must be close to the float64 one: {m}")
