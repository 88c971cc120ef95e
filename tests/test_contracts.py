"""Every registered model (and a plugin) keeps the contract of `mbrl_mujoco.testing`, and the checks catch a model
that breaks it."""

from __future__ import annotations

import pytest
import torch

from mbrl_mujoco.models import Prediction, model_names
from mbrl_mujoco.testing import check_model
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
