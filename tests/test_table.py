"""The table command's numbers against a hand computation on a store filled with known returns, in every format."""

from __future__ import annotations

import csv
import io
import json
import math
import re

import numpy as np
import pytest

from mbrl_mujoco.cli import main as cli_main
from mbrl_mujoco.events import EpisodeEvent
from mbrl_mujoco.results import ResultsStore, RunEpisodes, StoreError
from mbrl_mujoco.statistics import pool_episodes, summarize

SEEDS = [0, 1, 2]
EPISODES = 4
# (env, model) -> returns (seed × episode). Episode 0 is "random": -100 for everyone.
# pendulum: the oracle plans at -10; the random → oracle 80 % threshold is -100 + 0.8·90 = -28.
KNOWN = {
    ("pendulum", "det_nn"): [[-100, -60, -40, -30], [-100, -50, -35, -25], [-100, -70, -45, -29]],
    ("pendulum", "det_ensemble"): [[-100, -40, -20, -15], [-100, -30, -25, -10], [-100, -35, -28, -12]],
    ("pendulum", "oracle"): [[-100, -10, -10, -10], [-100, -11, -9, -10], [-100, -10, -10, -10]],
    ("reacher", "det_nn"): [[-100, -20, -10, -8], [-100, -22, -12, -9], [-100, -18, -11, -7]],
    ("reacher", "det_ensemble"): [[-100, -60, -50, -45], [-100, -65, -52, -40], [-100, -58, -49, -47]],
}
WALL = {"det_nn": 2.0, "det_ensemble": 5.0, "oracle": 1.0}  # seconds per episode


def hand_mean_se(values):
    flat = [float(v) for row in values for v in row]
    n = len(flat)
    mean = sum(flat) / n
    var = sum((v - mean) ** 2 for v in flat) / (n - 1)
    return mean, math.sqrt(var) / math.sqrt(n), n


def hand_seed_std(values):
    means = [sum(row) / len(row) for row in values]
    m = sum(means) / len(means)
    return math.sqrt(sum((x - m) ** 2 for x in means) / (len(means) - 1))


@pytest.fixture
def store_path(tmp_path):
    path = tmp_path / "known.db"
    with ResultsStore(path) as store:
        for (env, model), returns in KNOWN.items():
            cell = {"env": env, "model": model, "backend": "mujoco", "profile": "quick"}
            run = store.start_run(cell=cell, config={**cell, "seeds": SEEDS}, seeds=SEEDS)
            for e in range(EPISODES):
                store.add_episode(run, SEEDS, EpisodeEvent(
                    e, np.array([r[e] for r in returns], float),
                    diagnostics={"train_loss": np.full(3, 0.1), "one_step_mse": np.array([0.5, 1.0, np.nan]) if e else np.full(3, np.nan)},
                    timing={"planning": 0.5, "training": 0.25, "simulation": 0.125},
                ), wall_s=WALL[model])
            store.finish_run(run)
        # an interrupted run and a failed one: neither appears in the table
        cell = {"env": "pendulum", "model": "gp", "backend": "mujoco", "profile": "quick"}
        store.start_run(cell=cell, config=cell, seeds=SEEDS)
        failed = store.start_run(cell={**cell, "model": "anchored_ensemble"}, config=cell, seeds=SEEDS)
        store.finish_run(failed, error="RuntimeError: boom")
    return path


def table(path, fmt, *extra):
    import contextlib

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert cli_main(["table", "--results", str(path), "--format", fmt, *extra]) == 0
    return out.getvalue()


def test_json_carries_mean_se_count_per_cell(store_path):
    data = json.loads(table(store_path, "json"))
    cells = {(c["model"], c["task"]): c for c in data["cells"]}
    assert set(cells) == {(m, e) for e, m in KNOWN}
    for (env, model), returns in KNOWN.items():
        mean, se, n = hand_mean_se(returns)
        c = cells[(model, env)]
        assert c["mean"] == pytest.approx(mean, rel=1e-12)
        assert c["se"] == pytest.approx(se, rel=1e-12)
        assert c["count"] == n == 12
        assert c["robustness"] == pytest.approx(hand_seed_std(returns), rel=1e-12)
        assert c["se_seed"] == pytest.approx(hand_seed_std(returns) / math.sqrt(3), rel=1e-12)
        per_seed = np.mean(returns, axis=1)
        assert per_seed.min() <= c["ci_low"] <= per_seed.mean() <= c["ci_high"] <= per_seed.max()
        assert c["wall_s"] == pytest.approx(WALL[model] * EPISODES)
        assert c["wall_rel_det_nn"] == pytest.approx(WALL[model] / WALL["det_nn"])
        assert c["time_planning_s"] == pytest.approx(0.5 * EPISODES)
        assert c["diag_one_step_mse"] == pytest.approx(0.75)
        assert c["diag_train_loss"] == pytest.approx(0.1)
    # best per task among the learnt models (the oracle never counts)
    assert {k for k, c in cells.items() if c["best"]} == {("det_ensemble", "pendulum"), ("det_nn", "reacher")}


def test_sample_efficiency_by_hand(store_path):
    data = json.loads(table(store_path, "json"))
    cells = {(c["model"], c["task"]): c for c in data["cells"]}
    # pendulum: random -100, oracle mean over episodes 1..3 = -10, threshold -28.
    assert cells[("det_nn", "pendulum")]["oracle_return"] == pytest.approx(np.mean(np.array(KNOWN[("pendulum", "oracle")])[:, 1:]))
    assert cells[("det_nn", "pendulum")]["random_return"] == -100
    # det_nn seed means: -60, -43.3, -28 → reaches -28 at episode 3; det_ensemble: -35, -24.3 → episode 2
    assert cells[("det_nn", "pendulum")]["episodes_to_threshold"] == 3
    assert cells[("det_ensemble", "pendulum")]["episodes_to_threshold"] == 2
    assert cells[("oracle", "pendulum")]["episodes_to_threshold"] == 1
    # reacher has no oracle run
    assert cells[("det_nn", "reacher")]["episodes_to_threshold"] is None


def test_markdown_numbers_and_bold(store_path):
    text = table(store_path, "markdown")
    returns = text.split("### Returns")[1].split("###")[0]
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]]
            for line in returns.splitlines() if line.startswith("| ") and "Model" not in line and "---" not in line}
    header = next(line for line in returns.splitlines() if line.startswith("| Model"))
    assert [c.strip() for c in header.split("|")[2:-1]] == ["Pendulum", "Reacher"]
    assert list(rows) == ["Deterministic NN", "Deterministic Ensemble", "Oracle (simulator)"]  # oracle last
    for (env, model), values in KNOWN.items():
        mean, se, _ = hand_mean_se(values)
        label = {"det_nn": "Deterministic NN", "det_ensemble": "Deterministic Ensemble", "oracle": "Oracle (simulator)"}[model]
        cell = rows[label][["pendulum", "reacher"].index(env)]
        expected = f"{mean:.2f} ± {se:.2f}"
        best = (model, env) in {("det_ensemble", "pendulum"), ("det_nn", "reacher")}
        assert cell == (f"**{expected}**" if best else expected)
    assert rows["Oracle (simulator)"][1] == "—"
    sample = text.split("### Sample efficiency")[1].split("###")[0]
    assert "| Deterministic NN | 3 | — |" in sample
    compute = text.split("### Compute time")[1].split("###")[0]
    assert "| Deterministic Ensemble | 20 s (2.5×) | 20 s (2.5×) |" in compute
    assert "| Deterministic NN | 8 s (1.0×) | 8 s (1.0×) |" in compute
    assert "### Model diagnostics: one-step prediction error" in text and "train_loss" not in text
    diag = text.split("### Model diagnostics: one-step prediction error")[1]
    assert "| Deterministic NN | 0.75 | 0.75 |" in diag


def test_latex_numbers_and_bold(store_path):
    text = table(store_path, "latex")
    returns = text.split("\\end{table*}")[0]
    for (env, model), values in KNOWN.items():
        mean, se, _ = hand_mean_se(values)
        cell = f"{mean:.2f} \\pm {se:.2f}"
        best = (model, env) in {("det_ensemble", "pendulum"), ("det_nn", "reacher")}
        assert (f"$\\mathbf{{{cell}}}$" if best else f"${cell}$") in returns
    assert returns.count("\\mathbf") == 2
    assert re.search(r"\\hline\nOracle \(simulator\) &", returns)
    assert text.count("\\begin{tabular}") == text.count("\\end{tabular}") >= 7


def test_csv_numbers_and_bold(store_path):
    rows = list(csv.DictReader(io.StringIO(table(store_path, "csv"))))
    assert len(rows) == len(KNOWN)
    for row in rows:
        mean, se, n = hand_mean_se(KNOWN[(row["task"], row["model"])])
        assert float(row["mean"]) == pytest.approx(mean, rel=1e-12)
        assert float(row["se"]) == pytest.approx(se, rel=1e-12)
        assert int(row["count"]) == n
        assert row["best"] == str((row["model"], row["task"]) in {("det_ensemble", "pendulum"), ("det_nn", "reacher")})


def real_config(env, model, seeds, **overrides):
    """A resolved quick-profile configuration as stored (a variant wherever `overrides` change a setting)."""
    from mbrl_mujoco.config import config_to_dict
    from mbrl_mujoco.profiles import resolve_config

    return config_to_dict(resolve_config(env, model, profile="quick", seeds=seeds, device="cpu", overrides=overrides))


def test_a_variant_is_a_row_of_its_own(store_path):
    with ResultsStore(store_path) as store:
        cell = {"env": "reacher", "model": "det_nn", "backend": "mujoco", "profile": "quick"}
        run = store.start_run(cell=cell, config=real_config("reacher", "det_nn", [7], **{"planner.horizon": "5"}),
                              seeds=[7])
        for e in range(2):
            store.add_episode(run, [7], EpisodeEvent(e, np.array([5.0 + e])), wall_s=1.0)
        store.finish_run(run)
    with ResultsStore(store_path, readonly=True) as store:
        cells = {(c.env, c.model, c.variant): c for c in summarize(store)}
    assert cells[("reacher", "det_nn", "planner.horizon=5")].returns.tolist() == [[5.0, 6.0]]
    assert math.isnan(cells[("reacher", "det_nn", "planner.horizon=5")].robustness)  # one seed: no spread
    assert cells[("reacher", "det_nn", "")].returns.tolist() == KNOWN[("reacher", "det_nn")]  # replaced by nothing
    text = table(store_path, "markdown")
    # the variant's 5.5 is the best reacher row; the profile's own det_nn row is still there, now not bold
    assert "| Deterministic NN · planner.horizon=5 | — | **5.50 ± 0.50 (1 of 3 seeds, 2 of 4 episodes)** |" in text
    mean, se, _ = hand_mean_se(KNOWN[("reacher", "det_nn")])
    assert f"| Deterministic NN | -57.00 ± 8.36 | {mean:.2f} ± {se:.2f} |" in text
    records = json.loads(table(store_path, "json"))["cells"]
    assert sorted(r["variant"] for r in records if (r["task"], r["model"]) == ("reacher", "det_nn")) == [
        "", "planner.horizon=5"]


def test_an_oracle_of_fewer_episodes_alone_on_its_task_stands_for_its_profiles_row(tmp_path):
    """As the walkers' oracle, which runs 11 of the learners' 100 episodes: the row of the profile's own
    configuration, saying how many it ran, and what normalises the task, until an oracle run of every episode
    comes; then that one is the row and the shorter a variant of its own."""
    path = tmp_path / "short.db"
    cell = {"env": "reacher", "model": "oracle", "backend": "mujoco", "profile": "quick"}

    def add(model, returns, **overrides):
        with ResultsStore(path) as store:
            run = store.start_run(cell={**cell, "model": model}, config=real_config("reacher", model, [0], **overrides),
                                  seeds=[0])
            for e, value in enumerate(returns):
                store.add_episode(run, [0], EpisodeEvent(e, np.array([value])), wall_s=1.0)
            store.finish_run(run)

        with ResultsStore(path, readonly=True) as store:
            return {(c.model, c.variant): c for c in summarize(store)}

    add("det_nn", [-50.0] + [-20.0] * 7)  # the quick profile's 8 reacher episodes
    cells = add("oracle", [-50.0, -2.0, -4.0], episodes="3")
    assert sorted(cells) == [("det_nn", ""), ("oracle", "")] and cells[("oracle", "")].n_episodes == 3
    assert cells[("det_nn", "")].oracle_return == -3.0  # the mean of its planned episodes
    for text in (table(path, "markdown"), table(path, "markdown", "--against-paper")):
        assert "| Oracle (simulator) | -18.67 ± 15.68 (3 of 8 episodes) |" in text
    cells = add("oracle", [-50.0] + [-1.0] * 7)
    assert cells[("oracle", "")].n_episodes == 8 and cells[("oracle", "episodes=3")].n_episodes == 3
    assert cells[("det_nn", "")].oracle_return == -1.0


def test_runs_of_other_seeds_pool_and_a_rerun_seed_supersedes(tmp_path):
    path = tmp_path / "pooled.db"
    cell = {"env": "pendulum", "model": "gp", "backend": "mujoco", "profile": "quick"}

    def add(seeds, returns, **overrides):
        run = store.start_run(cell=cell, config=real_config("pendulum", "gp", seeds, **overrides), seeds=seeds)
        for e in range(2):
            store.add_episode(run, seeds, EpisodeEvent(e, np.array([r[e] for r in returns], float)), wall_s=3.0)
        store.finish_run(run)
        return run

    with ResultsStore(path) as store:
        other = add([5], [[-1, -1]], **{"model.gp_mode": "fitted"})  # another variant: never pooled with the rest
        first = add([0, 1], [[-9, -8], [-7, -6]])
        add([2], [[-5, -4]])
        rerun = add([1], [[-3, -2]])  # seed 1 again: replaces it, and with it the lockstep run of seeds 0 and 1
        with pytest.raises(StoreError, match="different episode counts"):
            pool_episodes([store.episodes(rerun), RunEpisodes(seeds=[9], returns=np.zeros((1, 3)), wall=np.zeros(3),
                                                               timing={}, diagnostics={})])
    with ResultsStore(path, readonly=True) as store:
        summary, fitted = summarize(store)
    assert summary.variant == "" and fitted.variant == "gp_mode=fitted"
    assert summary.returns.tolist() == [[-3, -2], [-5, -4]]  # seeds 1 and 2, in seed order
    assert first not in summary.run_ids and rerun in summary.run_ids and other not in summary.run_ids
    assert fitted.run_ids == (other,) and fitted.returns.tolist() == [[-1, -1]]
    assert summary.wall == 2 * 2 * 3.0
    text = table(path, "markdown")
    assert "| Gaussian Process | 12 s in 2 runs |" in text and "| Gaussian Process · gp_mode=fitted | 6 s |" in text


@pytest.fixture
def uneven_path(tmp_path):
    """A pendulum store whose GP has run 1 of det_nn's 3 seeds (one still running them) and whose oracle 2 of its 4
    episodes (as the walkers' oracle, which does not learn); every return -1, det_nn 2 s an episode."""
    path = tmp_path / "uneven.db"
    with ResultsStore(path) as store:
        for model, seeds, episodes, wall in (("det_nn", [0, 1, 2], 4, 2.0), ("det_ensemble", [0, 1, 2], 4, 5.0),
                                             ("gp", [0], 4, 3.0), ("oracle", [0, 1, 2], 2, 1.0)):
            cell = {"env": "pendulum", "model": model, "backend": "mujoco", "profile": "quick"}
            run = store.start_run(cell=cell, config={**cell, "seeds": seeds}, seeds=seeds)
            for e in range(episodes):
                store.add_episode(run, seeds, EpisodeEvent(e, np.full(len(seeds), -1.0)), wall_s=wall)
            store.finish_run(run)
    return path


def test_a_return_with_fewer_seeds_or_episodes_than_its_tasks_others_says_how_many(uneven_path):
    returns = table(uneven_path, "markdown").split("### Returns")[1].split("###")[0]
    assert "| Deterministic Ensemble | **-1.00 ± 0.00** |" in returns  # all tied: each learnt model in bold
    assert "| Gaussian Process | **-1.00 ± 0.00 (1 of 3 seeds)** |" in returns
    assert "| Oracle (simulator) | -1.00 ± 0.00 (2 of 4 episodes) |" in returns


def test_compute_is_relative_per_seed_and_episode_where_the_counts_differ_from_det_nns(uneven_path):
    """A cell with fewer seeds than det_nn or fewer episodes is set against det_nn's time per seed and episode, and
    says so; one with the same counts, against its whole time."""
    compute = table(uneven_path, "markdown").split("### Compute time")[1].split("###")[0]
    # det_nn: 8 s for 3 seeds × 4 episodes, 0.667 s each; the GP 3 s a seed-episode, the oracle 2 s / 6
    assert "| Deterministic Ensemble | 20 s (2.5×) |" in compute
    assert "| Gaussian Process | 12 s (4.5× a seed-episode) |" in compute
    assert "| Oracle (simulator) | 2 s (0.5× a seed-episode) |" in compute
    cells = {c["model"]: c for c in json.loads(table(uneven_path, "json"))["cells"]}
    assert cells["gp"]["wall_rel_det_nn"] == pytest.approx(4.5) and cells["gp"]["wall_rel_per_seed_episode"]
    assert cells["det_ensemble"]["wall_rel_det_nn"] == pytest.approx(2.5)
    assert not cells["det_ensemble"]["wall_rel_per_seed_episode"]


def test_faithful_takes_each_task_on_the_engine_of_the_environment_it_rebuilds(tmp_path, capsys):
    """The paper's walkers on PyBullet and every other task on MuJoCo, as one group: the walkers' MuJoCo runs and
    the pendulum's PyBullet runs are left out."""
    from mbrl_mujoco.config import config_to_dict
    from mbrl_mujoco.profiles import resolve_config

    path = tmp_path / "engines.db"
    with ResultsStore(path) as store:
        for env, backend, offset in [("pendulum", "mujoco", 0), ("pendulum", "pybullet", 50), ("hopper", "mujoco", 70),
                                     ("hopper", "pybullet", 90)]:
            config = resolve_config(env, "det_nn", profile="paper", seeds=[0], backend=backend, device="cpu")
            run = store.start_run(cell={"env": env, "model": "det_nn", "backend": backend, "profile": "paper"},
                                  config=config_to_dict(config), seeds=[0])
            for e in range(2):
                store.add_episode(run, [0], EpisodeEvent(e, np.array([offset + e], float)), wall_s=1.0)
            store.finish_run(run)
    with ResultsStore(path, readonly=True) as store:
        cells = summarize(store, backend="faithful")
    assert [(c.env, c.backend, c.engine, c.mean) for c in cells] == [("pendulum", "faithful", "mujoco", 0.5),
                                                                    ("hopper", "faithful", "pybullet", 90.5)]
    text = table(path, "markdown", "--backend", "faithful", "--section", "returns")
    assert "Returns (profile paper, backend faithful)" in text
    assert "mujoco for Pendulum; pybullet for Hopper" in text and "| **0.50 ± 0.50** | **90.50 ± 0.50** |" in text
    records = json.loads(table(path, "json", "--backend", "faithful"))["cells"]
    assert [(r["task"], r["backend"], r["engine"]) for r in records] == [("pendulum", "faithful", "mujoco"),
                                                                       ("hopper", "faithful", "pybullet")]
    assert {r["engine"] for r in json.loads(table(path, "json", "--backend", "pybullet"))["cells"]} == {"pybullet"}


def test_filters_and_empty_store(store_path, tmp_path, capsys):
    assert cli_main(["table", "--results", str(store_path), "--profile", "paper"]) == 2
    err = capsys.readouterr().err
    assert "no finished runs" in err and "profile paper" in err and "finished runs exist for profile quick" in err
    empty = tmp_path / "empty.db"
    with ResultsStore(empty) as store:
        store.start_run(cell={"env": "pendulum", "model": "gp", "backend": "mujoco", "profile": "quick"}, config={}, seeds=[0])
    before = empty.read_bytes()
    assert cli_main(["table", "--results", str(empty)]) == 2
    assert "no finished runs" in capsys.readouterr().err and empty.read_bytes() == before
    assert cli_main(["table", "--results", str(tmp_path / "nope.db")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "nope.db").exists()


def test_table_opens_the_store_read_only(store_path):
    with ResultsStore(store_path, readonly=True) as store:
        with pytest.raises(StoreError, match="was opened read-only"):
            store.delete_runs([1])
        assert len(summarize(store)) == len(KNOWN)


def test_out_writes_the_table_and_never_overwrites_a_store(store_path, tmp_path, capsys):
    out = tmp_path / "table.md"
    assert cli_main(["table", "--results", str(store_path), "--out", str(out)]) == 0
    assert out.read_text() == table(store_path, "markdown") and capsys.readouterr().out == ""
    before = store_path.read_bytes()
    other = tmp_path / "other.db"
    other.write_bytes(before)
    for target, message in [
        (store_path, "is an SQLite file (a results store?); refusing to overwrite it"),
        (other, "is an SQLite file"),
        (tmp_path / "missing" / "t.md", f"folder {tmp_path / 'missing'} does not exist"),
        (tmp_path, "is a folder; give a file name"),
    ]:
        assert cli_main(["table", "--results", str(store_path), "--out", str(target)]) == 2
        assert message in capsys.readouterr().err
    assert store_path.read_bytes() == before and other.read_bytes() == before


def test_against_paper_puts_the_papers_table1_beside_ours_and_ranks_both(store_path, tmp_path, capsys):
    text = table(store_path, "markdown", "--against-paper")
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]]
            for line in text.split("### Ranking")[0].splitlines() if line.startswith("| ") and "Model" not in line}
    mean, se, _ = hand_mean_se(KNOWN[("pendulum", "det_nn")])
    assert rows["Deterministic NN"][:2] == [f"{mean:.2f} ± {se:.2f}", "-424.68 ± 25.76"]
    assert rows["Concrete Dropout NN"][:2] == ["—", "**-315.40 ± 18.70**"]  # not run here; the paper's best
    assert rows["Oracle (simulator)"][1] == "—"
    # ranks among the two models that ran, the paper's re-counted among them: the ensemble leads on the pendulum
    # (ours and the paper's), the NN on our reacher but not on the paper's (−35.22 against −34.05)
    assert "| Deterministic NN | 2 / 2 (of 2) | 1 / 2 (of 2) |" in text
    assert "| Concrete Dropout NN | — | — |" in text

    def five_models(path, gp_seeds):
        means = {"det_nn": -30.0, "det_ensemble": -20.0, "concrete_dropout": -40.0, "anchored_ensemble": -10.0,
                 "gp": -25.0, "prob_ensemble": -15.0}  # the probabilistic ensemble: not in the paper
        with ResultsStore(path) as store:
            for model, value in means.items():
                seeds = gp_seeds if model == "gp" else [0, 1]
                cell = {"env": "reacher", "model": model, "backend": "mujoco", "profile": "paper"}
                run = store.start_run(cell=cell, config={**cell, "seeds": seeds}, seeds=seeds)
                for e in range(2):
                    store.add_episode(run, seeds, EpisodeEvent(e, np.array([value - 1, value + 1][:len(seeds)])),
                                      wall_s=1.0)
                store.finish_run(run)
        return table(path, "markdown", "--against-paper")

    # the GP's seeds run separately and one is still missing: flagged, and ranked once they are all in; the other
    # four ranked among themselves (the paper's reacher among them: dropout, ensemble, anchored, NN)
    partial = five_models(tmp_path / "partial.db", [0])
    assert "| Gaussian Process | -26.00 ± 0.00 (1 of 2 seeds) | -31.80 ± 0.36 |" in partial
    for line in ["| Anchored Ensembling | 1 / 3 (of 4) |", "| Deterministic Ensemble | 2 / 2 (of 4) |",
                 "| Deterministic NN | 3 / 4 (of 4) |", "| Concrete Dropout NN | 4 / 1 (of 4) |",
                 "| Gaussian Process | — |"]:
        assert line in partial.split("### Ranking")[1]
    one = tmp_path / "one.db"
    with ResultsStore(one) as store:  # one model alone: nothing to rank it against, the paper's rank beside
        cell = {"env": "reacher", "model": "gp", "backend": "mujoco", "profile": "paper"}
        run = store.start_run(cell=cell, config={**cell, "seeds": [0]}, seeds=[0])
        store.add_episode(run, [0], EpisodeEvent(0, np.array([-5.0])), wall_s=1.0)
        store.finish_run(run)
    assert "| Gaussian Process | — / 2 |" in table(one, "markdown", "--against-paper")
    full = tmp_path / "full.db"
    returns, ranks = five_models(full, [0, 1]).split("### Ranking")
    assert "| Probabilistic Ensemble (PETS) | -15.00 ± 0.58 | — |" in returns  # the paper has no such model
    assert "Probabilistic Ensemble" not in ranks  # ranked among the paper's five only, which it does not shift:
    # ours: anchored 1, ensemble 2, gp 3, det_nn 4, dropout 5; the paper's reacher: dropout 1, gp 2, ensemble 3, ...
    for line in ["| Anchored Ensembling | 1 / 4 |", "| Deterministic Ensemble | 2 / 3 |", "| Gaussian Process | 3 / 2 |",
                 "| Deterministic NN | 4 / 5 |", "| Concrete Dropout NN | 5 / 1 |"]:
        assert line in ranks
    assert cli_main(["table", "--results", str(full), "--format", "json", "--against-paper"]) == 2
    assert "the comparison with the paper is a markdown or latex table, not json" in capsys.readouterr().err


def test_the_platform_of_each_cell_is_shown_and_carried(tmp_path):
    """Cells of two platforms get P1 and P2, named in the note; json carries each cell's platforms; a store whose
    runs recorded none has no platform table."""
    from mbrl_mujoco.machine import describe, platform_info

    here = platform_info()
    other = {**here, "cpu": "AuthenticAMD AMD EPYC 9R14 (family 25, model 17)"}
    path = tmp_path / "two.db"
    with ResultsStore(path) as store:
        for model, platform in (("det_nn", here), ("oracle", other)):
            cell = {"env": "pendulum", "model": model, "backend": "mujoco", "profile": "quick"}
            run = store.start_run(cell=cell, config={**cell, "seeds": SEEDS}, seeds=SEEDS, platform=platform)
            store.add_episode(run, SEEDS, EpisodeEvent(0, np.array([-1.0, -2.0, -3.0])), wall_s=1.0)
            store.finish_run(run)
    markdown = table(path, "markdown")
    section = markdown[markdown.index("### Platform"):]
    assert f"P1 = {describe(here)}; P2 = {describe(other)}" in section
    assert re.search(r"\| Deterministic NN +\| P1 +\|", section) and re.search(r"\| Oracle \(simulator\) +\| P2 +\|", section)
    records = {r["model"]: r for r in json.loads(table(path, "json"))["cells"]}
    assert records["oracle"]["platforms"] == [describe(other)]
    store_path_without = tmp_path / "none.db"
    with ResultsStore(store_path_without) as store:
        cell = {"env": "pendulum", "model": "det_nn", "backend": "mujoco", "profile": "quick"}
        run = store.start_run(cell=cell, config={**cell, "seeds": SEEDS}, seeds=SEEDS)
        store.add_episode(run, SEEDS, EpisodeEvent(0, np.array([-1.0, -2.0, -3.0])), wall_s=1.0)
        store.finish_run(run)
    assert "Platform" not in table(store_path_without, "markdown")
    assert table(path, "markdown", "--section", "platform").startswith("### Platform")
    assert [r["platforms"] for r in json.loads(table(path, "json", "--section", "platform"))["cells"]] == [
        [describe(here)], [describe(other)]]


def add_paper_group(path):
    """The same pendulum cells once more under the paper profile: a store of two (profile, backend) groups."""
    with ResultsStore(path) as store:
        for (env, model), returns in KNOWN.items():
            if env != "pendulum":
                continue
            cell = {"env": env, "model": model, "backend": "mujoco", "profile": "paper"}
            run = store.start_run(cell=cell, config={**cell, "seeds": SEEDS}, seeds=SEEDS)
            for e in range(EPISODES):
                store.add_episode(run, SEEDS, EpisodeEvent(e, np.array([r[e] for r in returns], float)),
                                  wall_s=WALL[model])
            store.finish_run(run)


@pytest.mark.parametrize("fmt", ["markdown", "latex"])
def test_the_paper_format_table_of_every_group_comes_first(store_path, fmt):
    add_paper_group(store_path)
    text = table(store_path, fmt)
    titles = re.findall(r"### (.+)" if fmt == "markdown" else r"\\caption\{([^:]+):", text)
    assert titles[:2] == ["Returns (profile paper, backend mujoco)", "Returns (profile quick, backend mujoco)"]
    assert not any(t.startswith("Returns") for t in titles[2:]) and len(titles) > 4


def test_the_section_names_are_in_the_help(capsys):
    from mbrl_mujoco.viz.tables import SECTIONS

    with pytest.raises(SystemExit):
        cli_main(["table", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert all(f"{name}: " in text for name in SECTIONS)
    from mbrl_mujoco.statistics import SAMPLE_EFFICIENCY_FRACTION

    assert f"{round(SAMPLE_EFFICIENCY_FRACTION * 100)} %" in SECTIONS["sample-efficiency"]


@pytest.mark.parametrize("fmt", ["markdown", "latex"])
def test_a_section_alone_in_markdown_and_latex(store_path, fmt):
    add_paper_group(store_path)
    text = table(store_path, fmt, "--section", "compute")
    titles = re.findall(r"### (.+)" if fmt == "markdown" else r"\\caption\{([^:]+):", text)
    assert titles == ["Compute time (profile paper, backend mujoco)", "Compute time (profile quick, backend mujoco)"]
    assert ("2.5×" in text) == (fmt == "markdown")  # det_ensemble 5 s against det_nn 2 s per episode
    diagnostics = table(store_path, fmt, "--section", "diagnostics")
    assert "one-step prediction error" in diagnostics and "Returns" not in diagnostics


def test_a_section_alone_in_csv_keeps_the_key_and_the_sections_columns(store_path):
    rows = list(csv.DictReader(io.StringIO(table(store_path, "csv", "--section", "returns"))))
    assert list(rows[0]) == ["profile", "backend", "engine", "task", "model", "variant", "run_ids", "config_hash",
                             "seeds", "episodes", "count", "mean", "se", "best"]
    det_nn = next(r for r in rows if (r["task"], r["model"]) == ("pendulum", "det_nn"))
    assert float(det_nn["mean"]) == pytest.approx(hand_mean_se(KNOWN[("pendulum", "det_nn")])[0])
    aggregate = list(csv.DictReader(io.StringIO(table(store_path, "csv", "--section", "aggregate"))))
    assert {r["model"] for r in aggregate} == {"det_nn", "det_ensemble"}  # the oracle has no normalised score
    assert all(k in _KEYS or k.startswith("aggregate_") for k in aggregate[0])


_KEYS = ("profile", "backend", "engine", "task", "model", "variant", "run_ids", "config_hash", "seeds", "episodes", "count")


def test_a_section_alone_in_json(store_path):
    data = json.loads(table(store_path, "json", "--section", "robustness"))
    assert data["section"] == "robustness" and set(data) == {"section", "cells"}
    det_nn = next(c for c in data["cells"] if (c["task"], c["model"]) == ("pendulum", "det_nn"))
    assert set(det_nn) == {*_KEYS, "robustness"}
    assert det_nn["robustness"] == pytest.approx(hand_seed_std(KNOWN[("pendulum", "det_nn")]))
    assert "statistic" in json.loads(table(store_path, "json", "--section", "returns"))
    improvement = json.loads(table(store_path, "json", "--section", "improvement"))["aggregate"][0]
    assert "improvement" in improvement and "rows" not in improvement
    aggregate = json.loads(table(store_path, "json", "--section", "aggregate"))["aggregate"][0]
    assert "rows" in aggregate and "improvement" not in aggregate


def test_bad_sections_are_clear_errors(store_path, tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        cli_main(["table", "--results", str(store_path), "--section", "headline"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'headline'" in err and "'returns', 'seeds', 'sample-efficiency'" in err
    assert cli_main(["table", "--results", str(store_path), "--section", "returns", "--against-paper"]) == 2
    assert "give it or --section, not both" in capsys.readouterr().err
    one_task = tmp_path / "one.db"
    with ResultsStore(one_task) as store:
        cell = {"env": "pendulum", "model": "det_nn", "backend": "mujoco", "profile": "quick"}
        run = store.start_run(cell=cell, config=cell, seeds=SEEDS)
        store.add_episode(run, SEEDS, EpisodeEvent(0, np.zeros(3)), wall_s=1.0)
        store.finish_run(run)
    for fmt in ("markdown", "json", "csv"):
        assert cli_main(["table", "--results", str(one_task), "--section", "aggregate", "--format", fmt]) == 2
        assert "these runs give no 'aggregate' table (IQM and mean over tasks" in capsys.readouterr().err
    from mbrl_mujoco.viz.tables import render

    with pytest.raises(ValueError, match="unknown section 'x'; valid sections: returns, seeds"):
        render([object()], "markdown", section="x")
