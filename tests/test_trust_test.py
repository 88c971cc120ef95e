"""The fast trust test on a tiny pendulum: its data are the oracle's runs, the true dynamics rank the planner's
sequences perfectly, the same seeds give the same scores, a plugin model runs through it as a built-in does, and
the command line reports, reads its own report back and refuses as it should."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from mbrl_mujoco.cli import main as cli_main
from mbrl_mujoco.trust_test import (DATA_SETS, HELD_OUT_OFFSET, SCORES, _ranking, collect, reference_config,
                                    run_trust_test)

TINY = {"buffer_size": "300", "planner.n_sequences": "40", "planner.horizon": "5", "episode_steps": "100"}
SEEDS = (0, 1)


pytestmark = pytest.mark.usefixtures("restore_threads")


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    folder = tmp_path_factory.mktemp("trust-data")
    return folder, run_trust_test("pendulum", ["det_nn", "gp"], profile="quick", seeds=SEEDS, data_dir=folder,
                                  overrides=TINY)


def test_the_reference_run_is_the_oracles_with_a_planned_buffer_at_its_end():
    config = reference_config("pendulum", profile="quick", seeds=SEEDS, overrides=TINY)
    assert (config.model.name, config.buffer_size, config.episodes) == ("oracle", 300, 4)  # ⌈300 / 100⌉ + 1
    data = collect(config)
    assert data.obs.shape == (2, 400, 3) and data.actions.shape == (2, 400, 1)
    np.testing.assert_array_equal(data.episode, np.repeat(np.arange(4), 100))
    np.testing.assert_array_equal(data.obs[:, 1:100], data.next_obs[:, :99])  # one trajectory per episode
    first = data.episode != np.roll(data.episode, 1)
    assert np.isnan(data.physics[:, first]).all() and np.isfinite(data.physics[:, ~first]).all()


def test_every_model_gets_every_score_at_every_data_set(data):
    folder, (scores, timing) = data
    assert [m.model for m in scores] == ["det_nn", "gp"] and set(timing) == {"reference", "held_out"}
    for m in scores:
        assert list(m.scores) == list(DATA_SETS) and m.fit_s > 0 and m.score_s > 0
        for data_set in DATA_SETS:
            assert set(m.scores[data_set]) == set(SCORES)
            assert all(v.shape == (2,) for v in m.scores[data_set].values())
            assert np.isfinite(m.scores[data_set]["one_step_mse"]).all()
            assert (-1 <= m.scores[data_set]["ranking_rho"]).all() and (m.scores[data_set]["ranking_rho"] <= 1).all()
    [nn, gp] = scores
    assert np.isnan(nn.scores["late"]["nll"]).all() and np.isfinite(gp.scores["late"]["nll"]).all()
    assert nn.mean("late", "one_step_mse") < nn.mean("random", "one_step_mse")  # more data, a better fit
    assert len(list(folder.glob("pendulum-*.npz"))) == 2  # the reference and the held-out runs, kept


def test_the_same_seeds_give_the_same_scores_and_the_kept_data_are_the_runs(data):
    folder, (scores, _) = data
    again, timing = run_trust_test("pendulum", ["det_nn"], profile="quick", seeds=SEEDS, data_dir=folder,
                                   overrides=TINY)
    for data_set in DATA_SETS:
        for score in SCORES:
            np.testing.assert_array_equal(again[0].scores[data_set][score], scores[0].scores[data_set][score])
    fresh = collect(reference_config("pendulum", profile="quick", seeds=[s + HELD_OUT_OFFSET for s in SEEDS],
                                     overrides=TINY))
    kept = collect(reference_config("pendulum", profile="quick", seeds=[s + HELD_OUT_OFFSET for s in SEEDS],
                                    overrides=TINY), folder)
    for name in ("obs", "actions", "next_obs", "physics", "episode"):
        np.testing.assert_array_equal(getattr(kept, name), getattr(fresh, name))


def test_a_buffer_half_full_after_the_first_episode_makes_it_both_random_and_early(data):
    """300 transitions, episodes of 200 steps: the first episode is the random data set and the early one."""
    folder, _ = data
    longer = {**TINY, "episode_steps": "200"}
    [nn], _ = run_trust_test("pendulum", ["det_nn"], profile="quick", seeds=SEEDS, data_dir=folder, overrides=longer)
    assert list(nn.scores) == list(DATA_SETS)
    assert nn.scores["random"] is nn.scores["early"] and nn.scores["late"] is not nn.scores["early"]


def test_the_true_dynamics_rank_the_sequences_perfectly():
    """The criterion against the obvious reference: the oracle scoring the sequences itself."""
    from mbrl_mujoco.loop import build_model
    from mbrl_mujoco.profiles import resolve_config
    from mbrl_mujoco.tasks import get_task

    held_out = collect(reference_config("pendulum", profile="quick", seeds=SEEDS, overrides=TINY))
    config = resolve_config("pendulum", "oracle", profile="quick", seeds=SEEDS, overrides=TINY)
    task = get_task("pendulum", **config.task_options)
    oracle = build_model(config, task, [torch.Generator() for _ in SEEDS])
    scores = _ranking(oracle, task, config, held_out, 3, torch.float64, torch.device("cpu"))
    np.testing.assert_allclose(scores["ranking_rho"], 1.0)
    np.testing.assert_allclose(scores["regret"], 0.0)


def test_the_command_reports_each_task_and_their_agreement_with_a_store(data, tmp_path, capsys):
    folder, _ = data
    from mbrl_mujoco.events import EpisodeEvent
    from mbrl_mujoco.results import ResultsStore

    store = tmp_path / "closed.db"
    with ResultsStore(store) as s:
        for env, means in (("pendulum", {"det_nn": -900.0, "gp": -300.0}), ("reacher", {"det_nn": -10.0, "gp": -40.0})):
            for model, mean in means.items():
                cell = {"env": env, "model": model, "backend": "mujoco", "profile": "quick"}
                run = s.start_run(cell=cell, config={**cell, "seeds": [0, 1]}, seeds=[0, 1])
                s.add_episode(run, [0, 1], EpisodeEvent(0, np.array([mean, mean])), wall_s=1.0)
                s.finish_run(run)
        # a run on the other engine, which the trust test (on MuJoCo) is not set against
        cell = {"env": "pendulum", "model": "det_nn", "backend": "pybullet", "profile": "quick"}
        run = s.start_run(cell=cell, config={**cell, "seeds": [0, 1]}, seeds=[0, 1])
        s.add_episode(run, [0, 1], EpisodeEvent(0, np.array([-1.0, -1.0])), wall_s=1.0)
        s.finish_run(run)
    argv = ["trust", "--envs", "pendulum,reacher", "--models", "det_nn,gp", "--seeds", "0,1", "--data", str(folder),
            *(x for k, v in TINY.items() for x in ("--set", f"{k}={v}")), "--results", str(store)]
    assert cli_main(argv) == 0
    out = capsys.readouterr().out
    assert out.count("### Data set: late") == 2 and out.count("### Against the closed loop") == 2
    assert "## Across 2 tasks" in out
    assert cli_main([*argv, "--format", "json"]) == 0
    printed = capsys.readouterr().out
    report = json.loads(printed)
    assert report["tasks"]["pendulum"]["closed_loop"] == {"det_nn": -900.0, "gp": -300.0}
    assert report["tasks"]["pendulum"]["closed_loop_per_seed"] == {"det_nn": [-900.0, -900.0], "gp": [-300.0, -300.0]}
    late = {env: report["tasks"][env]["agreement"]["late"] for env in ("pendulum", "reacher")}
    assert set(late["pendulum"]) >= {"one_step_mse", "horizon_mse", "ranking_rho", "regret"}
    assert "nll" not in late["pendulum"]  # one model alone has it
    for a in late["pendulum"].values():  # two models: τ is ±1, and +1 exactly when the score picks the best
        assert a["models"] == 2 and abs(a["kendall_tau"]) == 1 and (a["kendall_tau"] == 1) == a["picks_the_best"]
    for score, summary in report["across_tasks"]["late"].items():
        taus = [late[env][score]["kendall_tau"] for env in late]
        assert summary["kendall_tau_mean"] == pytest.approx(sum(taus) / 2) and summary["tasks"] == 2
        assert -1 <= summary["kendall_tau_low"] <= summary["kendall_tau_mean"] <= summary["kendall_tau_high"] <= 1
        assert summary["picks_the_best"] == sum(late[env][score]["picks_the_best"] for env in late)
        # The paper has the GP above det_nn on both (−417.49 against −424.68, −31.80 against −35.22), where the
        # store has it so on the pendulum only.
        for env in late:
            assert late[env][score]["picks_papers_best"] == (late[env][score]["picks"] == "gp")
        assert summary["papers_tasks"] == 2

    # The report's scores set against the store again, without fitting: the same report.
    saved = tmp_path / "trust.json"
    saved.write_text(printed)
    again = ["trust", "--envs", "pendulum,reacher", "--models", "det_nn,gp", "--results", str(store),
             "--scores", str(saved)]
    assert cli_main([*again, "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out) == report
    assert cli_main(again) == 0 and "## Across 2 tasks" in capsys.readouterr().out

    # Fitted a model at a time, the two reports read together: the same scores and agreement, the timings summed.
    parts = []
    for model in ("det_nn", "gp"):
        parts.append(tmp_path / f"{model}.json")
        assert cli_main([*argv[:4], model, *argv[5:], "--format", "json"]) == 0
        parts[-1].write_text(capsys.readouterr().out)
    both = [*again[:-2], "--scores", str(parts[0]), "--scores", str(parts[1]), "--format", "json"]
    assert cli_main(both) == 0
    joined = json.loads(capsys.readouterr().out)
    assert joined["across_tasks"] == report["across_tasks"]
    for env in ("pendulum", "reacher"):
        assert joined["tasks"][env]["agreement"] == report["tasks"][env]["agreement"]
        assert [m["per_seed"] for m in joined["tasks"][env]["models"]] == [
            m["per_seed"] for m in report["tasks"][env]["models"]]
        alone = [json.loads(p.read_text())["tasks"][env]["timing_s"]["total"] for p in parts]
        assert joined["tasks"][env]["timing_s"]["total"] == pytest.approx(sum(alone))
    for argv, message in (
            ([*again[:2], "hopper", *again[3:]], "has no trust test of hopper (it has: pendulum, reacher)"),
            ([*again[:4], "det_nn,det_ensemble", *again[5:]], "has no scores of det_ensemble on pendulum"),
            ([*again, "--data", str(folder)], "--data would change only a fit"),
            ([*again, "--scores", str(saved)], "det_nn on pendulum is in both")):
        assert cli_main(argv) == 2
        assert message in capsys.readouterr().err


def test_a_plugin_model_runs_through_the_trust_test_like_a_built_in(data, capsys):
    """The ridge regression of tests/test_model_plugins.py, named as `module:Class`: fitted and scored as det_nn."""
    folder, _ = data
    argv = ["trust", "--env", "pendulum", "--models", "det_nn,test_model_plugins:Ridge", "--seeds", "0,1", "--data",
            str(folder), *(x for k, v in TINY.items() for x in ("--set", f"{k}={v}")), "--format", "json"]
    assert cli_main(argv) == 0
    nn, ridge = json.loads(capsys.readouterr().out)["tasks"]["pendulum"]["models"]
    assert ridge["model"] == "test_model_plugins:Ridge" and ridge["fit_s"] > 0
    for data_set in DATA_SETS:
        for score in ("one_step_mse", "horizon_mse", "ranking_rho", "regret"):
            assert np.isfinite(ridge["per_seed"][data_set][score]).all()
        assert ridge["scores"][data_set]["nll"] is None  # no variance, as det_nn
        mean = np.mean(ridge["per_seed"][data_set]["one_step_mse"])
        assert ridge["scores"][data_set]["one_step_mse"] == pytest.approx(mean)


@pytest.mark.parametrize("argv, message", [
    (["--env", "pendulum", "--models", "oracle"], "the oracle is the truth the trust test scores against"),
    (["--env", "nowhere"], "unknown task 'nowhere'"),
    (["--env", "pendulum", "--models", "det_nn", "--results", "/nonexistent/r.db"], "does not exist"),
    (["--env", "pendulum", "--scores", "/nonexistent/trust.json"], "not a report of `mbrl-mujoco trust --format json`"),
    (["--env", "pendulum", "--scores", "t.json", "--set", "buffer_size=300"], "--set would change only a fit"),
])
def test_bad_requests_are_clear_errors(capsys, argv, message):
    assert cli_main(["trust", *argv]) == 2
    assert message in capsys.readouterr().err
