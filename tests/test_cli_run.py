"""`mbrl-mujoco run` and `mbrl-mujoco models`: validation before any work, stored results, failures, overrides."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

import mbrl_mujoco.loop as loop
from mbrl_mujoco.cli import main
from mbrl_mujoco.events import BaseObserver
from mbrl_mujoco.config import (
    ModelConfig,
    PlannerConfig,
    TrainConfig,
    config_from_dict,
    config_hash,
    config_to_dict,
    override_keys,
)
from mbrl_mujoco.profiles import NN_MODELS, resolve_config
from mbrl_mujoco.results import ResultsStore

SMALL = ["--profile", "quick", "--episodes", "2", "--n-seeds", "2", "--set", "planner.n_sequences=20",
         "--set", "planner.horizon=4", "--no-progress", "--threads", "1"]


pytestmark = pytest.mark.usefixtures("restore_threads")


def run(argv, capsys):
    """Exit code, stdout and stderr of `mbrl-mujoco run ...` (argparse errors exit through SystemExit)."""
    try:
        code = main(["run", *argv])
    except SystemExit as exit_:
        code = exit_.code
    out = capsys.readouterr()
    return code, out.out, out.err


# ---------------------------------------------------------------------------------------------------------------
# Bad input fails before any work


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--env", "pendulumm", "--model", "det_nn"], "unknown task 'pendulumm'; valid tasks: pendulum, inverted_pendulum"),
        (["--env", "pendulum", "--model", "mlp"], "unknown model 'mlp'; valid models: det_nn, det_ensemble"),
        (["--env", "pendulum", "--model", "det_nn", "--n-seeds", "0"], "--n-seeds: expected a positive integer, got 0"),
        (["--env", "pendulum", "--model", "det_nn", "--episodes", "-1"], "--episodes: expected a positive integer, got -1"),
        (["--env", "pendulum", "--model", "det_nn", "--seeds", "0,x"], "--seeds: expected comma-separated"),
        (["--env", "pendulum", "--model", "det_nn", "--seeds", "1", "--n-seeds", "2"], "not allowed with argument"),
        (["--env", "pendulum", "--model", "det_nn", "--seeds", str(2**70)], "seeds must be below 2**62"),
        (["--env", "pendulum", "--model", "det_nn", "--set", "planner.n_sequences"], "malformed setting 'planner.n_sequences'"),
        (["--env", "pendulum", "--model", "det_nn", "--set", "planner.sequences=5"], "unknown setting 'planner.sequences'; valid keys: model.hidden"),
        (["--env", "pendulum", "--model", "det_nn", "--set", "planner.n_sequences=many"], "bad value 'many' for setting 'planner.n_sequences': expected an integer"),
        (["--env", "pendulum", "--model", "det_nn", "--set", "model.hidden=64,x"], "expected comma-separated integers"),
        (["--env", "pendulum", "--model", "det_nn", "--set", "dtype=float16"], "unknown dtype 'float16'; valid dtypes: float32, float64"),
        (["--env", "pendulum", "--model", "det_nn", "--set", "episodes=0"], "episodes must be at least 1"),
        (["--env", "pendulum", "--model", "det_nn", "--set", "task_options.height_mode=mbbl"], "task 'pendulum' takes the options"),
        (["--env", "pendulum", "--model", "gp", "--set", "model.gp_mode=tuned"], "unknown model.gp_mode 'tuned'; valid values: faithful, fitted"),
        (["--env", "pendulum", "--model", "anchored_ensemble", "--set", "model.anchor_data_noise=0"], "ModelConfig.anchor_data_noise must be positive, got 0.0"),
        (["--env", "pendulum", "--model", "oracle", "--set", "model.hidden=8"], "oracle does not use the setting model.hidden"),
        (["--env", "pendulum", "--model", "det_nn", "--set", "seeds=1"], "unknown setting 'seeds'"),
        *[(["--env", "pendulum", "--model", "det_nn", "--set", setting], message) for setting, message in [
            ("planner.epsilon=1.5", "PlannerConfig.epsilon must lie in [0, 1], got 1.5"),
            ("planner.n_runners_up=600", "n_runners_up must lie in [0, n_sequences), got 600 with n_sequences = 500"),
            ("planner.horizon=0", "PlannerConfig.horizon must be at least 1, got 0"),
            ("model.train.lr=-1", "TrainConfig.lr must be a positive number, got -1.0"),
            ("model.train.val_fraction=1", "TrainConfig.val_fraction must lie in [0, 1), got 1.0"),
            ("model.train.batch_size=0", "TrainConfig.batch_size must be at least 1, got 0"),
            ("model.members=3", "det_nn does not use the setting model.members (a variant of it would behave as "
                                "the profile's own configuration); its settings: model.hidden,"),
            ("buffer_size=1", "buffer_size must be at least 2 (the models fit on one transition and validate on "
                              "another), got 1"),
            ("eval_horizon=0", "eval_horizon must be at least 1, got 0"),
            ("episode_steps=1", "episode_steps must be at least 2 (the random first episode must give the models "
                                "two transitions), or none for the task's horizon; got 1"),
            ("model.hidden=", "model.hidden of det_nn must list at least one layer width, e.g. 64,64; got none"),
        ]],
        # tensors larger than any machine's memory, refused naming the setting that sizes them
        (["--env", "pendulum", "--model", "det_nn", "--set", "planner.n_sequences=1000000000"],
         "GiB, more than this machine's"),
        (["--env", "pendulum", "--model", "det_nn", "--set", "planner.n_sequences=1000000000"],
         "from model.hidden × planner.n_sequences: lower it (or run fewer seeds at a time, --seeds)"),
        (["--env", "pendulum", "--model", "oracle", "--set", "planner.horizon=1000000000"],
         "from planner.n_sequences × planner.horizon: lower it"),
        (["--env", "pendulum", "--model", "gp", "--set", "buffer_size=2000000"], "from buffer_size: lower it"),
        # the probe's (issue 34, D7): the replay buffer, the exploration candidates, the weights and Adam's state
        (["--env", "pendulum", "--model", "det_nn", "--set", "buffer_size=100000000000"], "from buffer_size: lower it"),
        (["--env", "pendulum", "--model", "det_nn", "--set", "planner.n_explore_candidates=10000000000"],
         "from planner.n_explore_candidates: lower it"),
        (["--env", "pendulum", "--model", "det_nn", "--set", "model.hidden=200000,200000"], "from model.hidden: lower it"),
        (["--env", "pendulum", "--model", "det_nn", "--device", "tpu"], "--device: invalid choice: 'tpu' (choose from 'auto', 'cpu', 'cuda')"),
    ],
)
def test_bad_input_fails_before_any_work(argv, message, capsys, tmp_path, monkeypatch):
    def no_work(*args, **kwargs):
        raise AssertionError("the run started despite bad input")

    monkeypatch.setattr(loop, "run_cell", no_work)
    store = tmp_path / "results.db"
    code, out, err = run([*argv, "--results", str(store)], capsys)
    assert code == 2
    assert message in err, err
    assert not store.exists()  # nothing was created either


def test_cuda_without_a_gpu_fails_before_any_work(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    monkeypatch.setattr(loop, "run_cell", lambda *a, **k: pytest.fail("ran"))
    store = tmp_path / "results.db"
    code, _, err = run(["--env", "pendulum", "--model", "det_nn", "--device", "cuda", "--results", str(store)], capsys)
    assert code == 2 and "device 'cuda' was asked for but torch sees no CUDA GPU; use --device cpu or auto" in err
    assert not store.exists()


def test_interrupt_exits_130_and_keeps_the_stored_episodes(capsys, tmp_path, monkeypatch):
    real_run_cell = loop.run_cell

    class Stop(BaseObserver):  # after the second stored episode, as if the user pressed Ctrl-C
        def on_episode(self, event):
            if event.episode == 1:
                raise KeyboardInterrupt

    monkeypatch.setattr(loop, "run_cell", lambda config, observers: real_run_cell(config, [*observers, Stop()]))
    store_path = tmp_path / "r.db"
    code, _, err = run(["--env", "pendulum", "--model", "det_nn", "--results", str(store_path), *SMALL, "--episodes", "4"], capsys)
    assert code == 130 and "interrupted; the episodes finished so far are stored" in err
    with ResultsStore(store_path, readonly=True) as store:
        (record,) = store.runs()
        assert (record.status, record.error) == ("interrupted", "interrupted (Ctrl-C or SIGTERM)")  # a bench restarts it
        assert store.episodes(record.id).returns.shape == (2, 2)


def test_foreign_results_file_fails_before_work(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(loop, "run_cell", lambda *a, **k: pytest.fail("ran"))
    foreign = tmp_path / "notes.txt"
    foreign.write_text("not a database")
    code, _, err = run(["--env", "pendulum", "--model", "det_nn", "--results", str(foreign)], capsys)
    assert code == 2 and "not a results store" in err


# ---------------------------------------------------------------------------------------------------------------
# Runs and what they store


def test_same_command_twice_same_numbers(capsys, tmp_path):
    store_path = tmp_path / "r.db"
    argv = ["--env", "pendulum", "--model", "det_nn", "--results", str(store_path), *SMALL]
    for _ in range(2):
        code, out, err = run(argv, capsys)
        assert code == 0, err
        assert "mean return" in out and "seed 1" in out
    with ResultsStore(store_path, readonly=True) as store:
        runs = store.runs()
        assert [r.status for r in runs] == ["done", "done"]
        assert runs[0].config_hash == runs[1].config_hash
        first, second = store.episodes(runs[0].id), store.episodes(runs[1].id)
        assert first.returns.shape == (2, 2) and np.isfinite(first.returns).all()
        np.testing.assert_array_equal(first.returns, second.returns)
        config = config_from_dict(runs[0].config)
        assert config.planner.n_sequences == 20 and config.seeds == (0, 1) and config.profile == "quick"
        assert config_hash(config) == runs[0].config_hash
        assert "one_step_mse" in first.diagnostics and "planning" in first.timing


def test_diverging_model_marks_the_run_failed_and_keeps_its_episodes(capsys, tmp_path, second_fit_diverges):
    store_path = tmp_path / "r.db"
    argv = ["--env", "pendulum", "--model", "det_nn", "--results", str(store_path), *SMALL, "--episodes", "4"]
    code, _, err = run(argv, capsys)
    assert code == 1
    assert f"ModelDiverged: {second_fit_diverges}" in err
    with ResultsStore(store_path, readonly=True) as store:
        (record,) = store.runs()
        assert record.status == "failed" and "ModelDiverged" in record.error and second_fit_diverges in record.error
        episodes = store.episodes(record.id)
        assert episodes.returns.shape == (2, 2)  # episodes 0 and 1 were stored before the second fit failed
        assert np.isfinite(episodes.returns).all()


def test_no_store_runs_without_a_file(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, _ = run(["--env", "pendulum", "--model", "oracle", "--no-store", *SMALL, "--episodes", "1"], capsys)
    assert code == 0 and "mean return" in out and "stored in" not in out
    assert not (tmp_path / "runs").exists()


# ---------------------------------------------------------------------------------------------------------------
# Configuration: profiles, overrides, hashing


TABLE_4 = {  # the paper's Table 4, (layers, width): det NN and det ensemble, concrete dropout, anchored ensemble
    "pendulum": ((2, 32), (2, 100), (2, 40)),
    "inverted_pendulum": ((2, 40), (2, 100), (2, 40)),
    "inverted_double_pendulum": ((2, 100), (2, 200), (2, 100)),
    "reacher": ((2, 200), (2, 500), (2, 200)),
    "hopper": ((3, 250), (3, 1024), (2, 500)),
    "half_cheetah": ((3, 250), (3, 1024), (2, 500)),
}


def test_paper_profile_is_the_papers_procedure():
    ensembles = ("det_ensemble", "anchored_ensemble", "prob_ensemble")
    for env, (nets, dropout, anchored) in TABLE_4.items():
        table = {"det_nn": nets, "det_ensemble": nets, "concrete_dropout": dropout, "anchored_ensemble": anchored}
        for model in ("det_nn", "det_ensemble", "concrete_dropout", "anchored_ensemble", "prob_ensemble", "gp", "oracle"):
            config = resolve_config(env, model, profile="paper", seeds=range(5), device="cpu")
            assert config.planner == PlannerConfig(n_sequences=500, horizon=20, epsilon=0.01, n_explore_candidates=50)
            assert config.buffer_size == 2000 and config.dtype == "float32" and config.seeds == (0, 1, 2, 3, 4)
            if model in NN_MODELS:  # the NN models train as the authors' Keras models did
                assert config.model.train == TrainConfig(
                    lr=1e-3, batch_size=32, max_epochs=30, val_fraction=0.1, patience=10, val_split="newest",
                    keep_optimizer=True, restore_best="early_stop",
                    member_order="own" if model in ensembles else "shared")
            assert not config.model.standardize
            if model in NN_MODELS:  # Table 4; the probabilistic ensemble, not in the paper, the det. ensemble's
                layers, width = table["det_ensemble" if model == "prob_ensemble" else model]
                assert config.model.hidden == (width,) * layers
            assert config.model.members == (5 if model in ensembles else 1)
    assert resolve_config("pendulum", "concrete_dropout", profile="paper", seeds=(0,), device="cpu").model.mc_samples == 20
    assert resolve_config("reacher", "gp", profile="paper", seeds=(0,), device="cpu").model.gp_mode == "faithful"
    episodes = {"pendulum": 50, "inverted_pendulum": 35, "inverted_double_pendulum": 100, "reacher": 50, "hopper": 100, "half_cheetah": 100}
    for env, n in episodes.items():
        assert resolve_config(env, "det_nn", profile="paper", seeds=(0,), device="cpu").episodes == n


def test_quick_profile_is_smaller_but_the_same_algorithm():
    paper = resolve_config("half_cheetah", "concrete_dropout", profile="paper", seeds=(0,), device="cpu")
    quick = resolve_config("half_cheetah", "concrete_dropout", profile="quick", seeds=(0,), device="cpu")
    assert quick.episodes < paper.episodes and quick.planner.n_sequences < paper.planner.n_sequences
    assert quick.model.mc_samples < paper.model.mc_samples and sum(quick.model.hidden) < sum(paper.model.hidden)
    assert quick.planner.epsilon == paper.planner.epsilon and quick.buffer_size == paper.buffer_size
    assert quick.model.gp_mode == paper.model.gp_mode and quick.model.standardize == paper.model.standardize


def test_overrides_parse_by_field_type():
    config = resolve_config(
        "hopper", "det_ensemble", profile="quick", seeds=(0,), device="cpu",
        overrides={
            "planner.n_sequences": "100", "model.hidden": "64, 64", "model.train.max_epochs": "5",
            "model.members": "4", "task_options.height_mode": "mbbl", "task_options.variant": "gymnasium",
            "episodes": "3", "dtype": "float64",
            "model.standardize": "true", "planner.epsilon": "0.05", "model.train.lr": "3e-4",
        },
    )
    assert config.planner.n_sequences == 100 and config.model.hidden == (64, 64)
    assert config.model.train.max_epochs == 5 and config.model.train.lr == 3e-4
    assert config.model.members == 4 and config.task_options == {"height_mode": "mbbl"}  # gymnasium: default
    gp = resolve_config("hopper", "gp", profile="quick", seeds=(0,), device="cpu", overrides={"model.gp_mode": "fitted"})
    assert gp.model.gp_mode == "fitted"
    assert config.episodes == 3 and config.dtype == "float64" and config.model.standardize is True
    assert config.planner.epsilon == 0.05
    assert "task_options.<name>" in override_keys() and "model.name" not in override_keys()


def test_config_round_trips_through_json_and_hashes_stably():
    config = resolve_config("hopper", "det_ensemble", profile="paper", seeds=(4, 2), device="cpu",
                            overrides={"task_options.height_mode": "mbbl", "task_options.variant": "gymnasium"})
    data = json.loads(json.dumps(config_to_dict(config)))
    assert config_from_dict(data) == config
    assert config_hash(config_from_dict(data)) == config_hash(config)
    other = resolve_config("hopper", "det_ensemble", profile="paper", seeds=(4, 2), device="cpu")
    assert config_hash(other) != config_hash(config)
    assert len(config_hash(config)) == 64


def test_resolve_config_errors_list_the_valid_choices():
    with pytest.raises(ValueError, match="valid tasks: pendulum, inverted_pendulum"):
        resolve_config("cartpole", "det_nn", profile="paper", seeds=(0,))
    with pytest.raises(ValueError, match="valid models: det_nn, det_ensemble"):
        resolve_config("pendulum", "bnn", profile="paper", seeds=(0,))
    with pytest.raises(ValueError, match="valid profiles: paper, quick"):
        resolve_config("pendulum", "det_nn", profile="fast", seeds=(0,))
    with pytest.raises(ValueError, match="seeds must be a non-empty"):
        resolve_config("pendulum", "det_nn", profile="paper", seeds=())
    with pytest.raises(ValueError, match="episodes must be at least 1"):
        resolve_config("pendulum", "det_nn", profile="paper", seeds=(0,), episodes=0)
    with pytest.raises(ValueError, match="valid devices: auto, cpu, cuda"):
        resolve_config("pendulum", "det_nn", profile="paper", seeds=(0,), device="tpu")
    assert resolve_config("pendulum", "det_nn", profile="paper", seeds=(0,)).device in ("cpu", "cuda")
    assert ModelConfig(name="det_nn").members == 1  # the dataclasses themselves stay plain


# ---------------------------------------------------------------------------------------------------------------
# `mbrl-mujoco models`


def test_models_command_lists_settings_per_profile(capsys):
    assert main(["models", "--env", "half_cheetah"]) == 0
    out = capsys.readouterr().out
    assert "1024×1024×1024" in out and "concrete_dropout" in out and "quick" in out and "paper" in out
    assert main(["models", "--env", "pendulum", "--profile", "paper", "--format", "json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {r["model"]["name"] for r in rows} == {"det_nn", "det_ensemble", "concrete_dropout", "anchored_ensemble",
                                                  "prob_ensemble", "gp", "oracle"}
    ensemble = next(r for r in rows if r["model"]["name"] == "det_ensemble")
    assert ensemble["model"]["members"] == 5 and ensemble["model"]["hidden"] == [32, 32] and ensemble["episodes"] == 50
    assert main(["models", "--keys"]) == 0
    out = capsys.readouterr().out
    assert "planner.n_sequences" in out.split() and "model.init  (he_normal | glorot_uniform)" in out
    assert "  hopper (gymnasium): variant=gymnasium, height_mode=relative" in out.splitlines()


def test_the_authors_choices_are_the_defaults_and_ours_is_one_flag():
    """Both profiles take the authors' code where the paper is silent; `--variant ours` puts back every one of our
    earlier readings, which are the settings' defaults (so stored configurations written before read the same)."""
    from mbrl_mujoco.config import ModelConfig
    from mbrl_mujoco.profiles import held_variants, variant_label

    expected = {
        "det_nn": dict(init="he_normal", loss_reduction="mean"),
        "det_ensemble": dict(init="he_normal", loss_reduction="mean"),
        "concrete_dropout": dict(regularizer_n="capacity", dropout_masks="per_row", loss_reduction="sum"),
        "anchored_ensemble": dict(anchor_lambda="per_output", anchor_init="separate", output_bias=False,
                                  regularizer_n="capacity", loss_reduction="mean"),
        "gp": dict(gp_kernel="shared", gp_normalize="mean_std", gp_mode="faithful"),
        "prob_ensemble": dict(pe_propagation="mean"),  # not the authors' model: their training only
    }
    for profile in ("paper", "quick"):
        for model, settings in expected.items():
            config = resolve_config("pendulum", model, profile=profile, seeds=(0,), device="cpu")
            assert {k: getattr(config.model, k) for k in settings} == settings
            assert config.task_options == {"variant": "paper", "angle": "arccos"}  # Pendulum-v0, the authors' reward
            ours = resolve_config("pendulum", model, profile=profile, seeds=(0,), device="cpu", variant="ours")
            plain = ModelConfig(name=model)
            assert {k: getattr(ours.model, k) for k in settings} == {k: getattr(plain, k) for k in settings}
            assert ours.model.train == dataclasses.replace(config.model.train, val_split="random",
                                                          keep_optimizer=False, restore_best="always",
                                                          member_order="shared")
            assert ours.task_options == {}
            assert variant_label(config) == "" and variant_label(ours) == "ours"
    alone = {("gp", "model.gp_kernel", "per_output"): "gp_kernel=per_output",
             ("det_nn", "model.train.val_split", "random"): "train.val_split=random",
             ("anchored_ensemble", "model.output_bias", "true"): "output_bias=true",
             ("oracle", "task_options.angle", "atan2"): "angle=atan2",
             ("oracle", "task_options.variant", "gymnasium"): "variant=gymnasium"}
    for (model, key, value), label in alone.items():  # each choice of the bundle also alone, as a --set key
        config = resolve_config("pendulum", model, profile="paper", seeds=(0,), device="cpu", overrides={key: value})
        assert variant_label(config) == label
    oracle = resolve_config("reacher", "oracle", profile="paper", seeds=(0,), device="cpu",
                            overrides={"task_options.variant": "gymnasium"})
    # the oracle's whole `ours` bundle is the task's variant: set alone, the run is also the `ours` run
    assert variant_label(oracle) == "ours" and held_variants(oracle) == ("ours",)
    assert held_variants(resolve_config("reacher", "oracle", profile="paper", seeds=(0,), device="cpu")) == ()
    with pytest.raises(ValueError, match="unknown variant 'theirs'; valid variants: ours"):
        resolve_config("pendulum", "gp", profile="paper", seeds=(0,), device="cpu", variant="theirs")
    with pytest.raises(ValueError, match="unknown model.gp_kernel 'joint'; valid values: shared, per_output"):
        resolve_config("pendulum", "gp", profile="paper", seeds=(0,), device="cpu",
                       overrides={"model.gp_kernel": "joint"})


def test_run_and_bench_agree_on_a_missing_results_folder(tmp_path, capsys, monkeypatch):
    """Both refuse a store whose folder does not exist (only the default runs/ is made for the user), before any work."""
    monkeypatch.setattr(loop, "run_cell", lambda *a, **k: pytest.fail("ran"))
    missing = tmp_path / "typo" / "results.db"
    code, _, err = run(["--env", "pendulum", "--model", "det_nn", "--results", str(missing)], capsys)
    assert code == 2 and f"folder {missing.parent} does not exist" in err
    from mbrl_mujoco.cli import main

    assert main(["bench", "--envs", "pendulum", "--models", "det_nn", "--results", str(missing)]) == 2
    assert f"folder {missing.parent} does not exist" in capsys.readouterr().err
    assert not missing.parent.exists()
