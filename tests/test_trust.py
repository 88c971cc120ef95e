"""Diagnostics against return: the rank correlations against scipy's, and against what a store with known
diagnostics must give, in the table's markdown and JSON."""

from __future__ import annotations

import contextlib
import csv
import io
import json

import numpy as np
import pytest
from scipy.stats import kendalltau, spearmanr

from mbrl_mujoco.cli import main as cli_main
from mbrl_mujoco.events import EpisodeEvent
from mbrl_mujoco.results import ResultsStore
from mbrl_mujoco.statistics import summarize
from mbrl_mujoco.trust import ALL_MODELS, ALL_TASKS, diagnostics_against_return, kendall, kendall_over_tasks, spearman

SEEDS = [0, 1, 2, 3]


def test_the_coefficients_are_scipys_with_ties_and_row_by_row():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(6, 25)).round(1)  # rounded: ties
    y = x + rng.normal(size=(6, 25))
    for row in range(6):
        assert spearman(x, y)[row] == pytest.approx(spearmanr(x[row], y[row]).statistic, abs=1e-12)
        assert kendall(x, y)[row] == pytest.approx(kendalltau(x[row], y[row]).statistic, abs=1e-12)
    assert np.isnan(spearman(np.ones(5), np.arange(5.0))) and np.isnan(kendall(np.ones(5), np.arange(5.0))[0])


def _store(path, one_step: dict) -> None:
    """Cells on two tasks whose seed s of model m returns -(10·rank + s) and has one-step error `one_step[(env,
    model)](s)`; the oracle reports the error too but must be left out."""
    with ResultsStore(path) as store:
        for (env, model), error in one_step.items():
            cell = {"env": env, "model": model, "backend": "mujoco", "profile": "quick"}
            run = store.start_run(cell=cell, config={**cell, "seeds": SEEDS}, seeds=SEEDS)
            rank = ["gp", "det_ensemble", "det_nn", "oracle"].index(model)
            for e in range(3):
                returns = np.array([-(10.0 * rank + s) for s in SEEDS])
                diagnostics = {"one_step_mse": np.array([np.nan if e == 0 else error(s) for s in SEEDS])}
                store.add_episode(run, SEEDS, EpisodeEvent(e, returns, diagnostics), wall_s=1.0)
            store.finish_run(run)


def test_an_error_that_ranks_as_the_return_does_correlates_fully(tmp_path):
    """On the pendulum the error grows as the return falls (ρ = τ = 1 over all models); on the reacher it is
    reversed (−1); 'all tasks' is their mean (0); within a model, its seeds alone; the oracle is never a point."""
    rank = {"gp": 0, "det_ensemble": 1, "det_nn": 2}
    one_step = {("pendulum", m): (lambda s, r=r: 0.1 * (10 * r + s) + 0.01) for m, r in rank.items()}
    one_step |= {("reacher", m): (lambda s, r=r: 10.0 - (10 * r + s)) for m, r in rank.items()}
    one_step |= {("pendulum", "oracle"): lambda s: 99.0, ("reacher", "oracle"): lambda s: 99.0}
    path = tmp_path / "known.db"
    _store(path, one_step)
    with ResultsStore(path, readonly=True) as store:
        cells = summarize(store)
    table = diagnostics_against_return(cells)["one_step_mse"]
    assert (table[(ALL_MODELS, "pendulum")].spearman, table[(ALL_MODELS, "pendulum")].kendall) == (1.0, 1.0)
    assert table[(ALL_MODELS, "pendulum")].n == 12  # three models × four seeds, no oracle
    assert table[(ALL_MODELS, "reacher")].spearman == pytest.approx(-1.0)
    across = table[(ALL_MODELS, ALL_TASKS)]
    assert (across.spearman, across.tasks, across.n) == (pytest.approx(0.0), 2, 24)
    assert (across.spearman_low, across.spearman_high) == (pytest.approx(0.0), pytest.approx(0.0))  # +1 and −1 in each
    assert table[("gp", "pendulum")].spearman == 1.0 and table[("gp", "pendulum")].n == 4
    assert table[("gp", "pendulum")].spearman_low <= 1.0 == table[("gp", "pendulum")].spearman_high
    assert not any(model == "oracle" for model, _ in table)
    assert "nll" not in diagnostics_against_return(cells)  # recorded by none

    markdown = io.StringIO()
    with contextlib.redirect_stdout(markdown):
        assert cli_main(["table", "--results", str(path)]) == 0
    text = markdown.getvalue()
    section = text[text.index("### Diagnostics against return: one-step prediction error"):]
    assert "| all models | ρ 1.00 [1.00, 1.00], τ 1.00 [1.00, 1.00] (12) | ρ -1.00" in section
    records = io.StringIO()
    with contextlib.redirect_stdout(records):
        assert cli_main(["table", "--results", str(path), "--format", "json"]) == 0
    rows = json.loads(records.getvalue())["diagnostics_against_return"]
    row = next(r for r in rows if (r["model"], r["task"]) == (ALL_MODELS, ALL_TASKS))
    assert (row["diagnostic"], row["n"], row["tasks"]) == ("one_step_mse", 24, 2)

    # The section alone, in every format: its tables, its records, a CSV line per coefficient.
    def section(fmt: str) -> str:
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            assert cli_main(["table", "--results", str(path), "--section", "diagnostics-vs-return", "--format", fmt]) == 0
        return out.getvalue()

    assert section("markdown").startswith("### Diagnostics against return: one-step prediction error")
    assert "\\caption{Diagnostics against return" in section("latex")
    assert json.loads(section("json"))["diagnostics_against_return"] == rows
    lines = list(csv.DictReader(io.StringIO(section("csv"))))
    assert len(lines) == len(rows) and {line["model"] for line in lines} == {ALL_MODELS, "gp", "det_ensemble", "det_nn"}


def test_too_few_points_give_no_coefficient(tmp_path):
    path = tmp_path / "few.db"
    _store(path, {("pendulum", "det_nn"): lambda s: np.nan if s else 0.5, ("pendulum", "gp"): lambda s: 0.1 * s})
    with ResultsStore(path, readonly=True) as store:
        table = diagnostics_against_return(summarize(store))["one_step_mse"]
    assert table[("det_nn", "pendulum")].n == 1 and np.isnan(table[("det_nn", "pendulum")].spearman)
    assert table[(ALL_MODELS, "pendulum")].n == 5 and not np.isnan(table[(ALL_MODELS, "pendulum")].spearman)
    assert (ALL_MODELS, ALL_TASKS) not in table  # one task: no mean over tasks


def test_the_figures_build_from_a_small_store_with_a_panel_per_diagnostic_and_task(tmp_path):
    from mbrl_mujoco.viz.plots import write_figures
    from mbrl_mujoco.viz.trust_figures import figure_calibration, figure_diagnostics_against_return

    path = tmp_path / "known.db"
    rank = {"gp": 0, "det_ensemble": 1, "det_nn": 2}
    _store(path, {(env, m): (lambda s, r=r: 0.1 * (10 * r + s) + 0.01) for env in ("pendulum", "reacher")
                  for m, r in rank.items()})
    with ResultsStore(path, readonly=True) as store:
        cells = summarize(store)
    rows = [c.row for c in cells]
    fig = figure_diagnostics_against_return(cells, rows)
    assert len(fig.axes) == 2 and all(ax.get_xscale() == "log" for ax in fig.axes)  # one diagnostic × two tasks
    assert fig.axes[0].get_title().startswith("ρ 1.00")
    assert figure_calibration(cells, rows) is None  # no coverage recorded
    written = {p.name for p in write_figures(cells, tmp_path)}
    assert "diagnostics_vs_return.png" in written and "calibration.png" not in written


def test_the_calibration_curve_is_the_mean_coverage_of_the_episodes_asked_for(tmp_path):
    from mbrl_mujoco.viz.trust_figures import calibration_curve, coverage_levels, figure_calibration

    path = tmp_path / "cov.db"
    with ResultsStore(path) as store:
        cell = {"env": "pendulum", "model": "gp", "backend": "mujoco", "profile": "quick"}
        run = store.start_run(cell=cell, config={**cell, "seeds": [0, 1]}, seeds=[0, 1])
        for e in range(7):
            coverage = {f"coverage_{level}": np.full(2, np.nan if e == 0 else min(1.0, level / 100 + 0.01 * e))
                        for level in (50, 95)}
            store.add_episode(run, [0, 1], EpisodeEvent(e, np.array([-1.0, -2.0]), coverage), wall_s=1.0)
        store.finish_run(run)
    with ResultsStore(path, readonly=True) as store:
        [cell] = summarize(store)
    assert coverage_levels([cell]) == [50, 95]
    np.testing.assert_allclose(calibration_curve(cell, [50, 95], slice(1, 3)), [0.515, 0.965])
    np.testing.assert_allclose(calibration_curve(cell, [50, 95], slice(-2, None)), [0.555, 1.0])
    fig = figure_calibration([cell], [cell.row])
    [ax] = fig.axes
    assert len(ax.lines) == 3  # the diagonal, the first and the last third


def test_rankings_that_no_resample_of_the_seeds_can_change_give_a_degenerate_interval():
    """Every seed of a model scores and returns the same: each resample has the rankings of the means."""
    seeds = np.ones((4, 5))
    scores = np.arange(4.0)[:, None] * seeds  # the models in the order of their returns
    returns = [np.full(3, 10.0 * m) for m in range(4)]
    assert kendall_over_tasks([(scores, returns)] * 4) == (1.0, 1.0, 1.0)
    assert kendall_over_tasks([(-scores, returns)] * 4) == (-1.0, -1.0, -1.0)
    mean, low, high = kendall_over_tasks([(scores, returns), (-scores, returns)])  # one task right, one reversed
    assert (mean, low, high) == (0.0, 0.0, 0.0)


def test_the_interval_holds_the_mean_and_widens_with_the_seeds_noise():
    rng = np.random.default_rng(0)

    def task(noise):
        means = np.arange(5.0)
        scores = means[:, None] + noise * rng.normal(size=(5, 5))
        scores[0, 1] = np.nan  # an undefined seed, as the NLL of a diverged fit
        return scores, [m + noise * rng.normal(size=int(rng.integers(3, 6))) for m in means]  # unequal seed counts

    widths = []
    for tasks in ([task(0.3) for _ in range(4)], [task(3.0) for _ in range(4)]):
        mean, low, high = kendall_over_tasks(tasks)
        taus = [kendall(np.nanmean(s, axis=1), [r.mean() for r in returns])[0] for s, returns in tasks]
        assert mean == pytest.approx(np.mean(taus)) and -1 <= low <= mean <= high <= 1
        assert kendall_over_tasks(tasks) == (mean, low, high)  # its own generator: the same interval on every call
        widths.append(high - low)
    assert widths[0] < widths[1]


@pytest.mark.parametrize("tasks, message", [
    ([], "no task"),
    ([(np.ones((1, 3)), [np.ones(2)])], "for 2 models or more"),
    ([(np.ones((2, 3)), [np.ones(2)])], "one array of returns per model"),
    ([(np.array([[1.0, 2.0], [np.nan, np.nan]]), [np.ones(2), np.ones(2)])], "a score on one seed at least"),
])
def test_kendall_over_tasks_refuses_what_it_cannot_rank(tasks, message):
    with pytest.raises(ValueError, match=message):
        kendall_over_tasks(tasks)
