"""A model from outside the package: `module:Class` and entry points through run, bench, table and the config."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest
import torch
from mbrl_mujoco.viz.tables import model_label

from mbrl_mujoco.cli import main as cli_main
from mbrl_mujoco.config import ModelConfig
from mbrl_mujoco.models import (
    ENTRY_POINTS,
    MODEL_NAMES,
    MODELS,
    DynamicsModel,
    FitReport,
    Prediction,
    model_class,
    model_names,
)
from mbrl_mujoco.models.mlp import DeterministicNN
from mbrl_mujoco.profiles import (
    PROFILED_MODELS,
    paper_profile,
    quick_profile,
    resolve_config,
    uses_setting,
)

RIDGE = "test_model_plugins:Ridge"


class Ridge(DynamicsModel):
    """Ridge regression of the observation change on [observation, action, 1], one closed-form fit per seed."""

    settings = ()
    label = "Ridge regression"
    penalty = 1e-3

    def fit(self, inputs: torch.Tensor, targets: torch.Tensor) -> FitReport:
        self.check_fit_data(inputs, targets)
        x = self._features(inputs)
        gram = x.transpose(1, 2) @ x + self.penalty * torch.eye(x.shape[-1], dtype=x.dtype, device=x.device)
        self.weights = torch.linalg.solve(gram, x.transpose(1, 2) @ targets)  # (S × in+1 × out), per seed
        loss = ((x @ self.weights - targets) ** 2).mean(dim=(1, 2)).cpu().numpy()
        return FitReport(epochs=np.ones(self.n_seeds, dtype=int), train_loss=loss, val_loss=loss)

    def predict(self, inputs: torch.Tensor, *, variance: bool = True) -> Prediction:
        self.check_queries(inputs)
        return Prediction(mean=self._features(inputs) @ self.weights, epistemic=None, aleatoric=None)

    @staticmethod
    def _features(inputs: torch.Tensor) -> torch.Tensor:
        return torch.cat([inputs, torch.ones_like(inputs[..., :1])], dim=-1)


class NotAModel:
    """A class that is no DynamicsModel."""


def run_args(db: Path, *extra: str) -> list[str]:
    return ["run", "--model", RIDGE, "--env", "pendulum", "--profile", "quick", "--episodes", "2", "--n-seeds", "2",
            "--set", "planner.n_sequences=20", "--set", "planner.horizon=4", "--results", str(db), "--no-progress",
            "--threads", "1", *extra]


def stored_models(db: Path) -> list[str]:
    with sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True) as conn:
        return sorted(row[0] for row in conn.execute("SELECT model FROM runs WHERE status = 'done'"))


@pytest.fixture
def plugin_installed(installed_entry_points):
    """An installed package registering Ridge as `ridge` and a broken plugin as `broken`."""
    installed_entry_points(ENTRY_POINTS, {"ridge": RIDGE, "broken": "no_such_package.models:Model"})


def test_the_ridge_model_runs_and_shows_under_its_label(tmp_path, capsys):
    db = tmp_path / "r.db"
    assert cli_main(run_args(db)) == 0
    assert stored_models(db) == [RIDGE]  # the store keeps the name given to --model
    capsys.readouterr()
    assert cli_main(["table", "--results", str(db)]) == 0
    assert any(line.startswith("| Ridge regression") for line in capsys.readouterr().out.splitlines())


def test_bench_runs_a_plugin_beside_a_built_in(tmp_path, capsys):
    from test_bench import bench_args

    db = tmp_path / "r.db"
    argv = bench_args(db, "--workers", "0", "--cell-runner", "test_bench:fake_runner", envs="pendulum",
                      models=f"det_nn,{RIDGE}")
    assert cli_main(argv) == 0
    assert stored_models(db) == sorted(["det_nn", RIDGE])


def test_a_plugin_gets_the_dataclass_defaults_under_every_profile():
    for profile in (paper_profile, quick_profile):
        assert profile("pendulum", RIDGE, 10)[0] == ModelConfig(name=RIDGE)
    config = resolve_config("pendulum", RIDGE, profile="paper", seeds=(0,), device="cpu")
    assert config.model == ModelConfig(name=RIDGE)
    assert not uses_setting(RIDGE, "model.hidden") and uses_setting(RIDGE, "planner.horizon")


class WideNN(DeterministicNN):
    """A network of one's own that sizes itself per profile and task (`profile_defaults`)."""

    label = "Wide NN"

    @classmethod
    def profile_defaults(cls, profile, env):
        return {"hidden": (96, 96) if profile == "paper" else (8,), "init": "he_normal" if env == "reacher" else
                "glorot_uniform"}


class BadDefaults(DeterministicNN):
    @classmethod
    def profile_defaults(cls, profile, env):
        return {"members": 3, "hiden": (8,)}  # a field it does not read, and a typo


def test_a_plugin_sizes_itself_per_profile_and_task():
    wide = "test_model_plugins:WideNN"
    paper = resolve_config("pendulum", wide, profile="paper", seeds=(0,), device="cpu").model
    quick = resolve_config("reacher", wide, profile="quick", seeds=(0,), device="cpu").model
    assert (paper.hidden, paper.init, quick.hidden, quick.init) == ((96, 96), "glorot_uniform", (8,), "he_normal")
    with pytest.raises(ValueError, match=r"sets 'members', 'hiden', which are not among its settings \(hidden,"):
        resolve_config("pendulum", "test_model_plugins:BadDefaults", profile="paper", seeds=(0,), device="cpu")


def test_the_profiles_size_every_built_in_model():
    assert set(PROFILED_MODELS) == set(MODEL_NAMES)


def test_an_entry_point_is_a_model_name(plugin_installed):
    assert model_names()[:len(MODEL_NAMES)] == MODEL_NAMES
    assert model_names()[len(MODEL_NAMES):] == ("ridge", "broken")
    assert model_class("ridge") is Ridge
    assert model_label("ridge") == "Ridge regression"
    assert model_class("det_nn") is MODELS["det_nn"]  # a broken plugin costs only itself


def test_a_table_reads_the_installed_plugins_once(plugin_installed, monkeypatch, tmp_path):
    """Reading entry points scans every installed distribution, and a table labels each row of every section: the
    read is done once, for an installed plugin's rows and those of one not installed here alike."""
    import importlib.metadata

    from mbrl_mujoco.events import EpisodeEvent
    from mbrl_mujoco.results import ResultsStore
    from mbrl_mujoco.statistics import summarize
    from mbrl_mujoco.viz.tables import render

    with ResultsStore(tmp_path / "r.db") as store:
        for model in ("ridge", "gone", RIDGE):
            run = store.start_run(cell={"env": "pendulum", "model": model, "backend": "mujoco", "profile": "quick"},
                                  config={}, seeds=[0, 1])
            for e in range(2):
                store.add_episode(run, [0, 1], EpisodeEvent(e, np.array([-1.0, -2.0]), {}, {"planning": 0.5}), wall_s=1.0)
            store.finish_run(run)
        cells = summarize(store)
    reads = []
    installed = importlib.metadata.entry_points
    monkeypatch.setattr(importlib.metadata, "entry_points", lambda **params: reads.append(params) or installed(**params))
    rows = [line for line in render(cells, "markdown").splitlines() if line.startswith("| R") or line.startswith("| g")]
    assert {row.split(" | ")[0] for row in rows} == {"| Ridge regression", "| gone"} and len(rows) > 6
    assert reads == [{"group": ENTRY_POINTS}]


def test_the_label_defaults_to_the_class_name():
    class Linear(Ridge):
        pass

    assert Linear.label == "Linear"
    assert model_label("no_such_model") == "no_such_model"  # a store from where a plugin was installed


@pytest.mark.parametrize(
    "model, message",
    [
        ("no_such_module:Ridge", "model 'no_such_module:Ridge' (no_such_module:Ridge) cannot be loaded: No module named"),
        ("test_model_plugins:Lasso", "model 'test_model_plugins:Lasso' (test_model_plugins:Lasso) cannot be loaded"),
        ("test_model_plugins:NotAModel", "is not a subclass of mbrl_mujoco.models.DynamicsModel"),
        ("broken", "model 'broken' (no_such_package.models:Model) cannot be loaded"),
        ("bnn", "unknown model 'bnn'; valid models: det_nn, det_ensemble"),
    ],
)
def test_a_broken_plugin_is_refused_by_name_before_any_work(model, message, tmp_path, capsys, plugin_installed):
    from test_bench import bench_args

    db = tmp_path / "r.db"
    run = [*run_args(db)]
    run[run.index(RIDGE)] = model
    bench = bench_args(db, "--workers", "0", "--cell-runner", "test_bench:fake_runner", models=f"det_nn,{model}")
    for argv in (run, bench):
        try:
            code = cli_main(argv)
        except SystemExit as exit_:
            code = exit_.code
        assert code == 2
        assert message in capsys.readouterr().err
        assert not db.exists()
    if model == "bnn":
        with pytest.raises(ValueError, match=r"valid models: .*oracle, ridge, broken, or module:Class"):
            model_class(model)


def test_a_setting_the_plugin_does_not_read_is_refused(tmp_path, capsys):
    db = tmp_path / "r.db"
    with pytest.raises(SystemExit) as exit_:
        cli_main(run_args(db, "--set", "model.hidden=8"))
    assert exit_.value.code == 2
    assert f"{RIDGE} does not use the setting model.hidden" in capsys.readouterr().err
    assert not db.exists()
