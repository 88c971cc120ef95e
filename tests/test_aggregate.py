"""The aggregate over tasks (IQM, mean, probability of improvement, stratified bootstrap) against hand computations,
and its table section and figure."""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import json

import numpy as np
import pytest
from scipy.stats import mannwhitneyu

from mbrl_mujoco import aggregate
from mbrl_mujoco.cli import main as cli_main
from mbrl_mujoco.events import EpisodeEvent
from mbrl_mujoco.results import ResultsStore
from mbrl_mujoco.statistics import summarize

SEEDS = [0, 1, 2]
# (env, model) -> returns (seed × episode). Episode 0 is random: -100 everywhere, so random_return = -100.
# pendulum's oracle plans at -10 (oracle_return -10), reacher's at -20; hopper has no oracle run.
KNOWN = {
    ("pendulum", "det_nn"): [[-100, -60, -40, -30], [-100, -50, -35, -25], [-100, -70, -45, -29]],
    ("pendulum", "det_ensemble"): [[-100, -40, -20, -15], [-100, -30, -25, -10], [-100, -35, -28, -12]],
    ("pendulum", "oracle"): [[-100, -10, -10, -10], [-100, -10, -10, -10], [-100, -10, -10, -10]],
    ("reacher", "det_nn"): [[-100, -20, -30, -22], [-100, -24, -28, -20], [-100, -40, -30, -26]],
    ("reacher", "det_ensemble"): [[-100, -60, -50, -45], [-100, -65, -52, -40], [-100, -58, -49, -47]],
    ("reacher", "oracle"): [[-100, -20, -20, -20], [-100, -20, -20, -20], [-100, -20, -20, -20]],
    ("hopper", "det_nn"): [[-100, -50, -50, -50], [-100, -40, -40, -40], [-100, -30, -30, -30]],
}
ORACLE = {"pendulum": -10.0, "reacher": -20.0}


def hand_scores(env, model):
    """Per-seed mean over all episodes, oracle-normalised with random -100."""
    return [(sum(row) / len(row) + 100) / (ORACLE[env] + 100) for row in KNOWN[(env, model)]]


def hand_iqm(values):
    values = sorted(values)
    cut = int(0.25 * len(values))  # trim_mean's cut: floor(0.25 n) from each end
    middle = values[cut:len(values) - cut]
    return sum(middle) / len(middle)


def fill(path, known=KNOWN):
    with ResultsStore(path) as store:
        for (env, model), returns in known.items():
            cell = {"env": env, "model": model, "backend": "mujoco", "profile": "quick"}
            seeds = SEEDS[:len(returns)]
            run = store.start_run(cell=cell, config={**cell, "seeds": seeds}, seeds=seeds)
            for e in range(len(returns[0])):
                store.add_episode(run, seeds, EpisodeEvent(e, np.array([r[e] for r in returns], float)), wall_s=1.0)
            store.finish_run(run)
    return path


@pytest.fixture
def store_path(tmp_path):
    return fill(tmp_path / "known.db")


def cells_of(path):
    with ResultsStore(path, readonly=True) as store:
        return summarize(store)


def table(path, fmt):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert cli_main(["table", "--results", str(path), "--format", fmt]) == 0
    return out.getvalue()


# -- point estimates ---------------------------------------------------------------------------------------------


def test_iqm_and_mean_by_hand():
    x = [7, 1, 100, 3, 2, 6, 5, 4]  # sorted 1..7, 100: the middle 50 % is 3, 4, 5, 6
    assert aggregate.iqm(x) == pytest.approx(4.5)
    assert aggregate.mean(x) == pytest.approx(128 / 8)
    assert aggregate.iqm([0, 10, 20, 1000]) == pytest.approx(15.0)  # one trimmed at each end
    # (seeds × tasks) pools every entry
    assert aggregate.iqm(np.array(x).reshape(4, 2)) == pytest.approx(4.5)
    # per resample along the last axis
    np.testing.assert_allclose(aggregate.iqm(np.array([x, [0, 10, 20, 1000, 0, 10, 20, 1000]]), axis=-1), [4.5, 15.0])
    np.testing.assert_allclose(aggregate.mean(np.array([[1, 2, 3], [4, 5, 9]]), axis=-1), [2.0, 6.0])


def test_normalised_scores_and_row_aggregate_by_hand(store_path):
    cells = cells_of(store_path)
    by_key = {(c.env, c.model): c for c in cells}
    for env in ORACLE:
        for model in ("det_nn", "det_ensemble"):
            cell = by_key[(env, model)]
            assert cell.random_return == -100 and cell.oracle_return == ORACLE[env]
            np.testing.assert_allclose(aggregate.normalised_scores(cell), hand_scores(env, model), rtol=1e-12)
    assert aggregate.normalised_scores(by_key[("hopper", "det_nn")]) is None
    agg = aggregate.aggregate_group(cells)
    assert agg.tasks == ("pendulum", "reacher", "hopper")
    assert [r.row for r in agg.rows] == [("det_nn", ""), ("det_ensemble", "")]  # the oracle left out
    assert agg.left_out == [("hopper", ("det_nn", ""), "no oracle run")]
    for r in agg.rows:
        pooled = hand_scores("pendulum", r.row[0]) + hand_scores("reacher", r.row[0])
        assert r.tasks == ("pendulum", "reacher") and r.n_scores == 6
        assert r.iqm == pytest.approx(hand_iqm(pooled), rel=1e-12)
        assert r.mean == pytest.approx(sum(pooled) / 6, rel=1e-12)
        assert r.iqm_low <= r.iqm <= r.iqm_high and r.mean_low <= r.mean <= r.mean_high


def test_an_oracle_not_above_random_gives_no_score(tmp_path):
    known = {**KNOWN, ("reacher", "oracle"): [[-100, -200, -200, -200]] * 3}  # oracle_return -200 < random
    cells = cells_of(fill(tmp_path / "bad.db", known))
    agg = aggregate.aggregate_group(cells)
    assert ("reacher", ("det_nn", ""), "oracle not above random") in agg.left_out
    assert all(r.tasks == ("pendulum",) for r in agg.rows)


# -- the stratified bootstrap --------------------------------------------------------------------------------------


def test_the_bootstrap_resamples_within_strata():
    strata = [np.zeros(3), np.ones(3), np.array([5.0, 6.0, 7.0, 8.0])]
    samples = aggregate.stratified_resamples(strata, 500, np.random.default_rng(1))
    assert samples.shape == (500, 10)
    assert (samples[:, :3] == 0).all() and (samples[:, 3:6] == 1).all()
    assert set(np.unique(samples[:, 6:])) == {5.0, 6.0, 7.0, 8.0}  # the third stratum's own values, all drawn


def test_tasks_whose_seeds_agree_contribute_no_spread():
    strata = [np.zeros(3), np.ones(3)]
    # every stratified resample is the same pooled sample: no spread, the point estimate itself
    assert aggregate.stratified_interval(strata, aggregate.mean) == (0.5, 0.5)
    assert aggregate.stratified_interval(strata, aggregate.iqm) == (0.5, 0.5)
    # a bootstrap of the pooled sample, ignoring the tasks, would see spread
    low, high = aggregate.stratified_interval([np.concatenate(strata)], aggregate.mean)
    assert high - low > 0.3
    # a constant task beside a varied one: the spread is the varied task's alone, scaled by its share
    varied = np.array([0.0, 1.0, 2.0, 3.0])
    low, high = aggregate.stratified_interval([np.full(4, 10.0), varied], aggregate.mean, seed=3)
    rng = np.random.default_rng(3)
    rng.integers(0, 4, size=(aggregate.AGGREGATE_RESAMPLES, 4))  # the constant task's draws
    alone = varied[rng.integers(0, 4, size=(aggregate.AGGREGATE_RESAMPLES, 4))].mean(axis=1)
    expected = aggregate.percentile_interval((10.0 + alone) / 2)
    assert (low, high) == pytest.approx(expected)


def test_the_interval_contains_the_estimate_and_repeats_with_its_seed():
    rng = np.random.default_rng(7)
    strata = [rng.normal(0.2, 0.1, 5), rng.normal(0.6, 0.2, 5), rng.normal(0.4, 0.05, 5)]
    pooled = np.concatenate(strata)
    for statistic in (aggregate.iqm, aggregate.mean):
        low, high = aggregate.stratified_interval(strata, statistic)
        assert low < statistic(pooled) < high
        assert aggregate.stratified_interval(strata, statistic) == (low, high)
        assert aggregate.stratified_interval(strata, statistic, seed=1) != (low, high)


# -- probability of improvement ----------------------------------------------------------------------------------


def test_probability_of_improvement_by_hand_with_ties():
    x = [np.array([1.0, 2.0, 3.0]), np.array([5.0, 7.0])]
    y = [np.array([2.0, 2.0]), np.array([5.0, 1.0, 9.0])]
    # task 1: pairs 1v2 ×2 → 0, 2v2 ×2 → ½ each, 3v2 ×2 → 1 each: 3 / 6
    # task 2: 5v5 ½, 5v1 1, 5v9 0, 7v5 1, 7v1 1, 7v9 0: 3.5 / 6
    expected = (3 / 6 + 3.5 / 6) / 2
    assert aggregate.probability_of_improvement(x, y) == pytest.approx(expected)
    by_scipy = np.mean([mannwhitneyu(a, b).statistic / (a.size * b.size) for a, b in zip(x, y)])
    assert aggregate.probability_of_improvement(x, y) == pytest.approx(by_scipy)
    assert aggregate.probability_of_improvement(x, y) + aggregate.probability_of_improvement(y, x) == pytest.approx(1)
    low, high = aggregate.improvement_interval(x, y)
    assert 0 <= low <= expected <= high <= 1
    assert aggregate.improvement_interval(x, y) == (low, high)
    # all seeds equal on every task: no spread
    same = [np.full(3, 0.5), np.full(2, 0.1)]
    assert aggregate.improvement_interval(same, same) == (0.5, 0.5)


def test_improvements_of_a_group_are_complementary(store_path):
    agg = aggregate.aggregate_group(cells_of(store_path))
    a, b = ("det_nn", ""), ("det_ensemble", "")
    assert set(agg.improvements) == {(a, b), (b, a)}
    assert agg.improvements[(a, b)].probability + agg.improvements[(b, a)].probability == pytest.approx(1)
    # by hand: pendulum, det_nn's seed means -57.5, -52.5, -61 vs the ensemble's -43.75, -41.25, -43.75: never above
    # reacher: det_nn's -43, -43, -49 vs -63.75, -64.25, -63.5: always above
    assert agg.improvements[(a, b)].probability == pytest.approx(0.5)
    assert agg.improvements[(a, b)].tasks == ("pendulum", "reacher")


# -- a variant against its faithful row ---------------------------------------------------------------------------


def test_the_interval_of_a_difference_resamples_each_row_on_its_own():
    x, y = [np.array([1.0, 2.0, 4.0])], [np.array([0.0, 0.5, 3.0, 3.5])]
    low, high = aggregate.difference_interval(x, y, aggregate.mean, seed=2)
    rng = np.random.default_rng(2)  # the reference: X's resamples first, then Y's, from one stream
    a = x[0][rng.integers(0, 3, size=(aggregate.AGGREGATE_RESAMPLES, 3))].mean(axis=1)
    b = y[0][rng.integers(0, 4, size=(aggregate.AGGREGATE_RESAMPLES, 4))].mean(axis=1)
    assert (low, high) == pytest.approx(aggregate.percentile_interval(a - b))
    assert low < 7 / 3 - 7 / 4 < high
    same = [np.full(3, 0.5)]
    assert aggregate.difference_interval(same, same, aggregate.iqm) == (0.0, 0.0)


def variant_of(cells, model, envs, label, shift):
    """Copies of `model`'s faithful cells on `envs` as the variant `label`, every return raised by `shift`."""
    return [dataclasses.replace(c, variant=label, returns=c.returns + shift) for c in cells
            if c.model == model and c.env in envs and not c.variant]


def pairs_above(x, y):
    """P(a seed of x beats one of y) by counting the pairs, ties ½."""
    return sum((a > b) + 0.5 * (a == b) for a in x for b in y) / (len(x) * len(y))


def test_a_variant_against_its_faithful_row_by_hand(store_path):
    cells = cells_of(store_path)
    variant = variant_of(cells, "det_nn", ("pendulum", "hopper"), "init=x", 4.0)
    oracle = variant_of(cells, "oracle", ("pendulum",), "init=x", -1.0)
    lone = [dataclasses.replace(c, model="gp", variant="init=x") for c in variant]  # no faithful gp row
    rows = [("det_nn", "init=x"), ("oracle", "init=x"), ("gp", "init=x"), ("det_nn", "")]
    learnt, reference = aggregate.compare_variants(cells + variant + oracle + lone, rows)
    assert (learnt.row, learnt.faithful, reference.row) == (rows[0], ("det_nn", ""), rows[1])  # gp and '' left out
    assert list(learnt.return_change) == ["pendulum", "hopper"] and learnt.seeds == (3, 3)
    for change in learnt.return_change.values():
        assert change.value == pytest.approx(4.0) and change.low <= 4.0 <= change.high
    # scored on the pendulum alone: hopper has no oracle run; every seed's score is 4 / 90 higher
    assert learnt.tasks == ("pendulum",)
    faithful = hand_scores("pendulum", "det_nn")
    assert learnt.faithful_iqm.value == pytest.approx(hand_iqm(faithful))
    assert learnt.score_change.value == pytest.approx(4 / 90)
    assert learnt.score_change.low <= 4 / 90 <= learnt.score_change.high
    assert learnt.improvement.value == pytest.approx(pairs_above([s + 4 / 90 for s in faithful], faithful))
    assert learnt.improvement.value == pytest.approx(7 / 9)
    # the oracle is a reference: its return changes, it has no score
    assert reference.return_change["pendulum"].value == pytest.approx(-1.0)
    assert reference.tasks == () and reference.score_change is None and reference.improvement is None


# -- the table section and the figure ----------------------------------------------------------------------------


def test_the_table_section_renders_its_numbers_in_markdown_json_and_csv(store_path):
    agg = aggregate.aggregate_group(cells_of(store_path))
    rows = {r.row[0]: r for r in agg.rows}
    text = table(store_path, "markdown")
    section = text.split("### Aggregate over tasks (profile quick, backend mujoco)")[1].split("###")[0]
    assert "| Model | tasks counted | IQM [95 % CI] | mean [95 % CI] |" in section
    nn, ens = rows["det_nn"], rows["det_ensemble"]
    nn_iqm = f"{nn.iqm:.2f} [{nn.iqm_low:.2f}, {nn.iqm_high:.2f}]"
    ens_iqm = f"{ens.iqm:.2f} [{ens.iqm_low:.2f}, {ens.iqm_high:.2f}]"
    best_nn = nn.iqm >= ens.iqm
    assert (f"| Deterministic NN | 2 | {f'**{nn_iqm}**' if best_nn else nn_iqm} | "
            f"{nn.mean:.2f} [{nn.mean_low:.2f}, {nn.mean_high:.2f}] |") in section
    assert f"| Deterministic Ensemble | 2 | {ens_iqm if best_nn else f'**{ens_iqm}**'} |" in section
    assert "Deterministic NN on Hopper (no oracle run)" in section and "Oracle" not in section.split("_\n")[1]
    poi = text.split("### Probability of improvement (profile quick, backend mujoco)")[1]
    imp = agg.improvements[(("det_nn", ""), ("det_ensemble", ""))]
    assert f"| Deterministic NN | — | {imp.probability:.2f} [{imp.low:.2f}, {imp.high:.2f}] |" in poi
    back = agg.improvements[(("det_ensemble", ""), ("det_nn", ""))]
    assert f"| Deterministic Ensemble | {back.probability:.2f} [{back.low:.2f}, {back.high:.2f}] | — |" in poi

    data = json.loads(table(store_path, "json"))
    assert len(data["cells"]) == len(KNOWN) and "statistic" in data  # the existing shape, untouched
    [group] = data["aggregate"]
    assert group["tasks"] == ["pendulum", "reacher", "hopper"] and group["resamples"] == 2000
    by_model = {r["model"]: r for r in group["rows"]}
    assert set(by_model) == {"det_nn", "det_ensemble"}
    pooled = hand_scores("pendulum", "det_nn") + hand_scores("reacher", "det_nn")
    assert by_model["det_nn"]["iqm"] == pytest.approx(hand_iqm(pooled), rel=1e-12)
    assert by_model["det_nn"]["mean"] == pytest.approx(sum(pooled) / 6, rel=1e-12)
    assert by_model["det_nn"]["tasks"] == ["pendulum", "reacher"] and by_model["det_nn"]["scores"] == 6
    [first] = [i for i in group["improvement"] if i["model"] == "det_nn"]
    assert first["over_model"] == "det_ensemble" and first["probability"] == pytest.approx(0.5)
    assert group["left_out"] == [{"task": "hopper", "model": "det_nn", "variant": "", "reason": "no oracle run"}]

    rows_csv = list(csv.DictReader(io.StringIO(table(store_path, "csv"))))
    assert len(rows_csv) == len(KNOWN)  # one line per cell still; the aggregate in columns of its own
    for row in rows_csv:
        if row["model"] == "oracle":
            assert row["aggregate_iqm"] == ""
        else:
            assert float(row["aggregate_iqm"]) == pytest.approx(by_model[row["model"]]["iqm"])
    nn_row = next(r for r in rows_csv if r["model"] == "det_nn")
    assert float(nn_row["p_improvement_over_det_ensemble"]) == pytest.approx(0.5)

    latex = table(store_path, "latex")
    assert "Aggregate over tasks" in latex and "\\textbf{IQM [95 \\% CI]}" in latex


def test_the_bold_iqm_is_among_the_rows_of_the_most_tasks(tmp_path):
    # An ensemble that ran the pendulum alone, and well, is not the best over the two tasks.
    known = {k: v for k, v in KNOWN.items() if k != ("reacher", "det_ensemble")}
    section = table(fill(tmp_path / "k.db", known), "markdown").split("### Aggregate over tasks")[1].split("###")[0]
    rows = {line.split(" | ")[0][2:]: line for line in section.splitlines() if line.startswith("| Det")}
    assert "| 1 |" in rows["Deterministic Ensemble"] and "**" not in rows["Deterministic Ensemble"]
    assert "| 2 | **" in rows["Deterministic NN"]
    assert "among the rows counted on the most tasks" in section


def test_a_task_normalised_by_an_oracle_of_fewer_seeds_says_so(tmp_path):
    """The reacher's oracle has run 1 of the 3 seeds of the cells it normalises (its other seeds still to come):
    their scores count, on its one seed's planned mean, and the note names the task."""
    known = {**KNOWN, ("reacher", "oracle"): KNOWN[("reacher", "oracle")][:1]}
    agg = aggregate.aggregate_group(cells_of(fill(tmp_path / "k.db", known)))
    assert {r.row[0]: r.tasks for r in agg.rows} == {"det_nn": ("pendulum", "reacher"),
                                                     "det_ensemble": ("pendulum", "reacher")}
    section = table(tmp_path / "k.db", "markdown").split("### Aggregate over tasks")[1].split("###")[0]
    assert "normalised by an oracle of fewer seeds than the cells it scores: Reacher (1 of 3 seeds)" in section
    assert "fewer seeds" not in table(fill(tmp_path / "full.db"), "markdown")


def test_the_figure_counts_the_tasks_of_a_row_scored_on_fewer(tmp_path):
    from mbrl_mujoco.viz import plots

    known = {k: v for k, v in KNOWN.items() if k != ("reacher", "det_ensemble")}
    cells = cells_of(fill(tmp_path / "k.db", known))
    fig = plots.figure_aggregate(aggregate.aggregate_group(cells), list(dict.fromkeys(c.row for c in cells)))
    left, right = fig.axes[:2]
    labels = [t.get_text() for t in left.get_yticklabels()]  # hopper has no oracle: the widest row has two tasks
    assert labels == ["Deterministic NN", "Deterministic Ensemble (1 of 2 tasks)"]
    assert [t.get_text() for t in right.get_xticklabels()] == ["Deterministic NN", "Deterministic Ensemble"]
    assert any(t.get_text().startswith("Aggregate over 2 tasks") for t in fig.texts)  # not the hopper, unscored


def test_a_group_of_one_task_gets_no_aggregate(tmp_path):
    one = {k: v for k, v in KNOWN.items() if k[0] == "pendulum"}
    path = fill(tmp_path / "one.db", one)
    assert aggregate.aggregate_group(cells_of(path)) is None
    text = table(path, "markdown")
    assert "### Returns" in text and "Aggregate over tasks" not in text and "Probability of improvement" not in text
    assert json.loads(table(path, "json"))["aggregate"] == []
    assert "aggregate_iqm" not in table(path, "csv").splitlines()[0]
    assert cli_main(["plot", "--results", str(path), "--out", str(tmp_path / "figs")]) == 0
    assert not (tmp_path / "figs" / "aggregate.png").exists()


def test_the_plot_writes_aggregate_png(store_path, tmp_path):
    from matplotlib.colors import to_rgb
    from PIL import Image

    from mbrl_mujoco.viz import plots

    out = tmp_path / "figs"
    assert cli_main(["plot", "--results", str(store_path), "--out", str(out), "--format", "png,svg"]) == 0
    assert (out / "aggregate.png").is_file() and (out / "aggregate.svg").is_file()
    image = Image.open(out / "aggregate.png")
    assert image.size[0] > 600 and image.size[1] > 300
    cells = cells_of(store_path)
    agg = aggregate.aggregate_group(cells)
    fig = plots.figure_aggregate(agg, list(dict.fromkeys(c.row for c in cells)))
    left, right = fig.axes[:2]
    intervals = left.collections  # one horizontal interval per row, top to bottom, in the model's colour
    for r, lines in zip(agg.rows, intervals):
        assert to_rgb(lines.get_colors()[0][:3]) == to_rgb(plots.MODEL_STYLES[r.row[0]]["color"])
        np.testing.assert_allclose(lines.get_segments()[0][:, 0], [r.iqm_low, r.iqm_high])
    numbers = sorted(t.get_text() for t in right.texts)
    assert numbers == sorted(f"{i.probability:.2f}" for i in agg.improvements.values())
