"""Every registered model and task (and a plugin of each) keeps the contract of `mbrl_mujoco.testing`, and the
checks catch a model or a task that breaks it."""

from __future__ import annotations

import numpy as np
import pytest

from mbrl_mujoco.models import Prediction, model_names
from mbrl_mujoco.tasks import TASK_NAMES, all_variants, task_names
from mbrl_mujoco.tasks.hopper import HEIGHT_REFS
from mbrl_mujoco.tasks.pendulum import Pendulum
from mbrl_mujoco.testing import check_model, check_task
from test_model_plugins import Ridge


@pytest.mark.parametrize("name", [*model_names(), "test_model_plugins:Ridge"])
def test_every_model_keeps_the_contract(name):
    check_model(name)


class SharesItsSeeds(Ridge):
    """Breaks seed independence: every seed fits on all seeds' data pooled."""

    def fit(self, inputs, targets):
        pooled = [t.reshape(1, -1, t.shape[-1]).expand(self.n_seeds, -1, -1) for t in (inputs, targets)]
        return super().fit(*pooled)


class WrongDtype(Ridge):
    def predict(self, inputs, *, variance=True):
        return Prediction(super().predict(inputs).mean.float(), None, None)


class AcceptsNaN(Ridge):
    def check_queries(self, inputs):
        pass


@pytest.mark.parametrize("broken, message", [
    ("SharesItsSeeds", "alone predicts otherwise than beside others"),
    ("WrongDtype", "the mean must be torch.float64"),
    ("AcceptsNaN", "predict on queries of the wrong width must raise ValueError, not RuntimeError"),
])
def test_the_checks_catch_a_broken_model(broken, message):
    with pytest.raises(AssertionError, match=message):
        check_model(f"test_contracts:{broken}")


TASKS = [
    *[pytest.param(name, {"variant": variant}, id=f"{name}-{variant}") for name, variant in all_variants()],
    pytest.param("pendulum", {"angle": "arccos"}, id="pendulum-arccos"),
    *[pytest.param("hopper", {"height_mode": mode}, id=f"hopper-{mode}") for mode in HEIGHT_REFS],
    *[pytest.param(name, {}, id=name) for name in task_names() if name not in TASK_NAMES],  # installed plugins
    pytest.param("test_task_plugins:ShortPendulum", {}, id="ShortPendulum"),
]


@pytest.mark.parametrize("name, options", TASKS)
def test_every_task_keeps_the_contract(name, options):
    check_task(name, **options)


class ForgetsATerm(Pendulum):
    """A fast path for the reward that leaves out the control cost."""

    def reward(self, obs, act):
        terms = self.reward_terms(obs, act)
        return terms["angle"] + terms["speed"]


class NamesTooFew(Pendulum):
    obs_names = ("cos_theta", "sin_theta")


class DocumentsAnotherLayout(Pendulum):
    """A pendulum that also observes its angle.

    ## Observation (4)
    """

    obs_names = ("cos_theta", "sin_theta", "theta_dot")


class ShadowsTheLayout(Pendulum):
    obs_names = ("cos_theta", "sin_theta", "names")  # task.obs.names is the layout's own tuple


class DrawsFromNumpysGlobalStream(Pendulum):
    def reset_state(self, rng):
        return np.random.uniform(-np.pi, np.pi, 1), np.random.uniform(-1, 1, 1)


class IgnoresItsGenerator(Pendulum):
    def reset_state(self, rng):
        return np.array([np.pi]), np.zeros(1)  # every seed starts hanging still


class IndexesTheFirstAxis(Pendulum):
    """Indexes the observation as `obs[:, i]`, which works on the loop's (S × obs_dim) and nothing else."""

    def reward_terms(self, obs, act):
        return {**super().reward_terms(obs, act), "speed": -0.1 * obs[:, self.obs.theta_dot] ** 2}


class NormalisesOverTheBatch(Pendulum):
    def reward_terms(self, obs, act):
        return {**super().reward_terms(obs, act), "ctrl": -0.001 * (act**2).sum(-1) / act.abs().max()}


class ComputesInFloat32(Pendulum):
    def reward_terms(self, obs, act):
        return {name: term.float() for name, term in super().reward_terms(obs, act).items()}


class NoActuatorRange(Pendulum):
    @property
    def act_low(self):
        return np.zeros(1)

    @property
    def act_high(self):
        return np.zeros(1)


class NoEpisodes(Pendulum):
    episodes = 0


@pytest.mark.parametrize("broken, message", [
    ("ForgetsATerm", "the reward terms must sum to the reward"),
    ("NamesTooFew", r"observation must be \(obs_dim,\) = \(2,\)"),
    ("DocumentsAnotherLayout", "DocumentsAnotherLayout's docstring documents 4 observations, obs_names has 3"),
    ("ShadowsTheLayout", "task.obs.names must be 2, its index"),
    ("DrawsFromNumpysGlobalStream", "reset_state must give the same state for the same seed"),
    ("IgnoresItsGenerator", "gives seeds 0 and 1 the same state"),
    ("IndexesTheFirstAxis", r"reward_terms\['speed'\] must be float64 \(2, 20, 3\)"),
    ("NormalisesOverTheBatch", "the batched reward must be each sample's alone"),
    ("ComputesInFloat32", "must be float64"),
    ("NoActuatorRange", "low < high"),
    ("NoEpisodes", "episodes must be a positive int"),
])
def test_the_checks_catch_a_broken_task(broken, message):
    with pytest.raises(AssertionError, match=message):
        check_task(f"test_contracts:{broken}")
