"""The oracle model: the simulator rolled out from the true state predicts exactly what stepping the simulator gives."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mbrl_mujoco.config import ModelConfig
from mbrl_mujoco.models import model_class
from mbrl_mujoco.models.oracle import Oracle
from mbrl_mujoco.sim.mujoco_sim import MujocoSim
from test_sim import ALL_TASKS, ToyHopper, make_task, random_actions, started_sim


def make_oracle(task, n_seeds: int, dtype=torch.float64) -> Oracle:
    generators = [torch.Generator().manual_seed(k) for k in range(n_seeds)]
    return model_class("oracle").for_task(
        task, backend="mujoco", config=ModelConfig(name="oracle"), generators=generators, dtype=dtype
    )


@pytest.fixture(params=ALL_TASKS)
def task(request):
    return make_task(request.param)


@pytest.mark.parametrize("horizon", [1, 20])
def test_imagine_equals_stepping_the_simulator(task, horizon):
    n_seeds, n_seq = 2, 3
    sim = started_sim(task, n_seeds, warmup=4)
    physics, obs = sim.get_state(), sim.observation()
    actions = random_actions(task, np.random.default_rng(7), (n_seeds, n_seq, horizon), beyond=1.2)
    oracle = make_oracle(task, n_seeds)
    oracle.observe_state(physics)
    predicted = oracle.imagine(torch.as_tensor(obs), torch.as_tensor(actions))
    assert predicted.shape == (n_seeds, n_seq, horizon, task.obs_dim) and predicted.dtype == torch.float64
    for n in range(n_seq):
        sim.set_state(physics)
        stepped = np.stack([sim.step(actions[:, n, t]) for t in range(horizon)], axis=1)
        np.testing.assert_array_equal(predicted[:, n].numpy(), stepped)


def test_imagine_returns_the_models_dtype_and_device():
    task = ToyHopper()
    sim = started_sim(task, 1)
    actions = torch.zeros(1, 2, 3, task.act_dim)
    oracle = make_oracle(task, 1, dtype=torch.float32)
    oracle.observe_state(sim.get_state())
    predicted = oracle.imagine(torch.as_tensor(sim.observation()), actions)
    assert predicted.dtype == torch.float32 and predicted.device.type == "cpu"
    assert predicted.shape == (1, 2, 3, task.obs_dim)


def test_imagine_does_not_disturb_the_caller_simulator():
    task = ToyHopper()
    sim = started_sim(task, 2)
    states = sim.get_state()
    oracle = make_oracle(task, 2)
    oracle.observe_state(states)
    oracle.imagine(torch.zeros(2, task.obs_dim), torch.zeros(2, 4, 5, task.act_dim))
    np.testing.assert_array_equal(sim.get_state(), states)


def test_fit_learns_nothing_and_reports_zeros():
    task = ToyHopper()
    oracle = make_oracle(task, 3)
    report = oracle.fit(torch.zeros(3, 10, task.obs_dim + task.act_dim), torch.zeros(3, 10, task.obs_dim))
    for field in (report.epochs, report.train_loss, report.val_loss):
        assert field.shape == (3,) and not field.any()


def test_bad_input_gets_clear_errors():
    task = ToyHopper()
    oracle = make_oracle(task, 2)
    sim = started_sim(task, 2)
    obs, physics = torch.as_tensor(sim.observation()), sim.get_state()
    with pytest.raises(ValueError, match=r"true state first: observe_state\(sim.get_state\(\)\)"):
        oracle.imagine(obs, torch.zeros(2, 1, 1, task.act_dim))
    with pytest.raises(ValueError, match="one row per seed"):
        oracle.observe_state(physics[:1])
    oracle.observe_state(physics)
    with pytest.raises(ValueError, match=r"\(S, N, H, 2\)"):
        oracle.imagine(obs, torch.zeros(2, 1, task.act_dim))
    with pytest.raises(ValueError, match="NaN or infinite"):
        oracle.imagine(obs, torch.full((2, 1, 1, task.act_dim), float("nan")))
    with pytest.raises(NotImplementedError, match="only through observe_state"):
        oracle.predict(torch.zeros(2, 5, task.obs_dim + task.act_dim))
    with pytest.raises(ValueError, match="inputs"):
        oracle.fit(torch.full((2, 4, task.obs_dim + task.act_dim), float("inf")), torch.zeros(2, 4, task.obs_dim))
    with pytest.raises(ValueError, match="empty buffer"):
        oracle.fit(torch.zeros(2, 0, task.obs_dim + task.act_dim), torch.zeros(2, 0, task.obs_dim))


def test_registry_builds_the_oracle_for_a_registered_task():
    task = make_task("pendulum")
    oracle = make_oracle(task, 1)
    assert isinstance(oracle, Oracle) and isinstance(oracle.sim, MujocoSim)
    assert (oracle.in_dim, oracle.out_dim) == (task.obs_dim + task.act_dim, task.obs_dim)
