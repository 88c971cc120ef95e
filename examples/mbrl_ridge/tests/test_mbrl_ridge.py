"""The plugin keeps mbrl-mujoco's contracts, under the names its entry points register (run after installing it)."""

from __future__ import annotations

import numpy as np
import torch

from mbrl_mujoco.config import ModelConfig
from mbrl_mujoco.models import model_class
from mbrl_mujoco.sim import make_sim
from mbrl_mujoco.tasks import task_class
from mbrl_mujoco.testing import check_model, check_task
from mbrl_ridge.point_mass import PointMass
from mbrl_ridge.ridge import Ridge


def test_the_entry_points_name_the_classes():
    assert model_class("ridge") is Ridge
    assert task_class("point_mass") is PointMass


def test_the_model_keeps_the_contract():
    check_model("ridge")                   # on the pendulum
    check_model("ridge", env="point_mass")  # on our own task


def test_the_task_keeps_the_contract():
    check_task("point_mass")


def test_ridge_learns_the_point_mass_from_one_random_episode():
    """The point mass is linear, so a linear model fitted on 40 random steps predicts the next 10 almost exactly."""
    task = PointMass()
    actions = np.random.default_rng(0).uniform(task.act_low, task.act_high, (50, 1, task.act_dim))
    with make_sim(task, 1) as sim:
        obs = np.stack([sim.reset([np.random.default_rng(0)]), *(sim.step(a) for a in actions)])
    inputs = torch.as_tensor(np.concatenate([obs[:-1], actions], axis=-1)).transpose(0, 1)  # (S=1 × 50 × 6)
    targets = torch.as_tensor(obs[1:] - obs[:-1]).transpose(0, 1)
    model = Ridge.for_task(task, config=ModelConfig(name="ridge"), generators=[torch.Generator()], dtype=torch.float64)
    model.fit(inputs[:, :40], targets[:, :40])
    error = (model.predict(inputs[:, 40:]).mean - targets[:, 40:]).abs().max()
    assert error < 1e-2 * targets.abs().max()
