"""What every model must satisfy, as checks a plugin package can run in its own CI:

    from mbrl_mujoco.testing import check_model
    check_model("mypkg.ridge:Ridge")          # raises AssertionError saying which promise is broken

`tests/test_contracts.py` runs it over every registered model. The checks, on a task's dimensions with made-up
data in float64 (so that equalities are exact up to summation order):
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
"""

from __future__ import annotations

import numpy as np
import torch

from mbrl_mujoco.profiles import resolve_config
from mbrl_mujoco.models import DynamicsModel, FitReport, Prediction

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
