"""The plot command: one PNG per task, a grid of all tasks and compute bars, drawn from what the store holds."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from PIL import Image

from mbrl_mujoco.cli import main as cli_main
from mbrl_mujoco.events import EpisodeEvent
from mbrl_mujoco.results import ResultsStore
from mbrl_mujoco.statistics import summarize
from mbrl_mujoco.viz import plots

ENVS = ("pendulum", "reacher", "hopper")
MODELS = ("det_nn", "gp", "oracle")
ROWS = [(m, "") for m in MODELS]
SEEDS = [0, 1, 2]
EPISODES = 6


def fill(path):
    rng = np.random.default_rng(0)
    with ResultsStore(path) as store:
        for env in ENVS:
            for k, model in enumerate(MODELS):
                cell = {"env": env, "model": model, "backend": "mujoco", "profile": "quick"}
                run = store.start_run(cell=cell, config=cell, seeds=SEEDS)
                for e in range(EPISODES):
                    level = -100 + (k + 1) * 20 * (1 - np.exp(-e))
                    store.add_episode(run, SEEDS, EpisodeEvent(e, level + rng.normal(0, 5, 3)),
                                      wall_s=0.1 * 10**k)
                store.finish_run(run)


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("plot")
    fill(tmp / "r.db")
    assert cli_main(["plot", "--results", str(tmp / "r.db"), "--out", str(tmp / "figs"), "--format", "png,svg"]) == 0
    return tmp


def test_one_png_per_task_a_grid_compute_bars_and_the_aggregate(figures):
    names = sorted(p.name for p in (figures / "figs").iterdir())
    expected = ["figure1", "figure1_onecolumn", *(f"curves_{e}" for e in ENVS), "curves_all", "compute_time",
                "aggregate"]
    assert names == sorted(f"{n}.{ext}" for n in expected for ext in ("png", "svg"))
    for name in expected:
        image = Image.open(figures / "figs" / f"{name}.png")
        assert image.size[0] > 600 and image.size[1] > 400


def test_curves_are_the_seed_mean_and_standard_error_without_smoothing(figures):
    """The plotted line is exactly the per-episode mean over seeds, and the band ± 1 standard error, light, in the
    model's colour, and the legend says what the band is."""
    with ResultsStore(figures / "r.db", readonly=True) as store:
        cells = summarize(store)
    fig = plots.figure_curves(cells, "reacher", ROWS)
    ax = fig.axes[0]
    for model, line in zip(MODELS, ax.get_lines()):
        cell = next(c for c in cells if c.env == "reacher" and c.model == model)
        np.testing.assert_allclose(line.get_xdata(), np.arange(EPISODES))  # the store's index: 0 is random
        np.testing.assert_allclose(line.get_ydata(), cell.returns.mean(axis=0))
        assert to_rgb(line.get_color()) == to_rgb(plots.MODEL_STYLES[model]["color"])
    band = ax.collections[0].get_paths()[0].vertices
    cell = next(c for c in cells if c.env == "reacher" and c.model == "det_nn")
    se = cell.returns.std(axis=0, ddof=1) / np.sqrt(len(SEEDS))
    assert band[:, 1].max() == pytest.approx((cell.returns.mean(axis=0) + se).max())
    assert band[:, 1].min() == pytest.approx((cell.returns.mean(axis=0) - se).min())
    assert ax.collections[0].get_alpha() <= 0.1
    assert ax.get_legend().get_title().get_text() == "mean of 3 seeds, band ± 1 standard error"


def test_the_caption_names_a_row_with_fewer_seeds(figures):
    import dataclasses

    with ResultsStore(figures / "r.db", readonly=True) as store:
        cells = summarize(store)
    fewer = [dataclasses.replace(c, returns=c.returns[:1]) if c.model == "gp" else c for c in cells]
    fig = plots.figure_curves(fewer, "reacher", ROWS)
    assert fig.axes[0].get_legend().get_title().get_text() == (
        "mean of 3 seeds, band ± 1 standard error (Gaussian Process: 1 seed)")
    # over several tasks (Figure 1), the task is named too
    one_task = [dataclasses.replace(c, returns=c.returns[:1]) if (c.model, c.env) == ("gp", "reacher") else c
                for c in cells]
    assert plots.figure1_caption(one_task, list(ENVS)) == (
        "mean of 3 seeds, band ± 1 standard error (Gaussian Process on Reacher: 1 seed); episode 0 is random")


def test_colours_are_the_same_on_every_figure(figures):
    with ResultsStore(figures / "r.db", readonly=True) as store:
        cells = summarize(store)
    grid = plots.figure_grid(cells, list(ENVS), ROWS)
    for ax in grid.axes[: len(ENVS)]:
        assert [to_rgb(line.get_color()) for line in ax.get_lines()] == [
            to_rgb(plots.MODEL_STYLES[m]["color"]) for m in MODELS
        ]
    marks = plots.figure_compute(cells, list(ENVS), ROWS).axes[0].get_lines()
    assert [to_rgb(line.get_color()) for line in marks] == [
        to_rgb(plots.MODEL_STYLES[m]["color"]) for m in MODELS for _ in ENVS]


def test_compute_time_is_one_mark_per_cell_on_named_duration_ticks(figures):
    """Each cell's whole wall-clock as one dot in its task's column (no bars from an arbitrary floor), on a log axis
    whose only ticks are named durations."""
    with ResultsStore(figures / "r.db", readonly=True) as store:
        cells = summarize(store)
    ax = plots.figure_compute(cells, list(ENVS), ROWS).axes[0]
    assert ax.get_yscale() == "log" and not ax.patches
    marks = ax.get_lines()
    assert len(marks) == len(ENVS) * len(MODELS) and all(line.get_marker() == "o" for line in marks)
    for line, (model, env) in zip(marks, [(m, e) for m in MODELS for e in ENVS]):
        cell = next(c for c in cells if (c.env, c.model) == (env, model))
        assert line.get_ydata()[0] == pytest.approx(cell.wall)  # 6 episodes × 0.1, 1, 10 s
        assert abs(line.get_xdata()[0] - ENVS.index(env)) < 0.5  # within its task's column
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert labels == ["1 s", "10 s", "1 min"]  # the walls are 0.6, 6 and 60 s: framed by the named ticks
    assert not ax.yaxis.get_minorticklocs().size
    bottom, top = ax.get_ylim()
    assert bottom < 0.6 and top > 60  # every mark in view
    assert ax.get_title().endswith("seeds in lockstep")


def test_time_ticks_frame_the_range_with_named_durations():
    assert plots.time_ticks(90, 5 * 3600) == [(60, "1 min"), (600, "10 min"), (3600, "1 h"), (36_000, "10 h")]
    assert plots.time_ticks(600, 600) == [(600, "10 min")]
    assert plots.time_ticks(0.01, 1e9)[0] == (1, "1 s") and plots.time_ticks(0.01, 1e9)[-1] == (3_600_000, "1000 h")


def test_a_cell_pooled_from_several_runs_is_hollow(figures):
    import dataclasses

    with ResultsStore(figures / "r.db", readonly=True) as store:
        cells = summarize(store)
    pooled = [dataclasses.replace(c, run_ids=(c.run_ids[0], 99)) if (c.env, c.model) == ("reacher", "gp") else c
              for c in cells]
    ax = plots.figure_compute(pooled, list(ENVS), ROWS).axes[0]
    hollow = [round(line.get_xdata()[0]) for line in ax.get_lines() if line.get_markerfacecolor() == "none"]
    assert hollow == [ENVS.index("reacher")]  # gp's mark in the reacher column, and only it
    assert "hollow: the sum of runs" in ax.get_title()


def test_env_filter_and_bad_input(figures, capsys):
    out = figures / "one"
    assert cli_main(["plot", "--results", str(figures / "r.db"), "--env", "hopper", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["compute_time.png", "curves_hopper.png", "figure1.png",
                                                     "figure1_onecolumn.png"]
    assert cli_main(["plot", "--results", str(figures / "r.db"), "--env", "walker", "--out", str(out)]) == 2
    assert "unknown task 'walker'; valid tasks:" in capsys.readouterr().err
    assert cli_main(["plot", "--results", str(figures / "r.db"), "--env", "half_cheetah", "--out", str(out)]) == 2
    assert "no finished runs" in capsys.readouterr().err
    assert cli_main(["plot", "--results", str(figures / "nope.db"), "--out", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert cli_main(["plot", "--results", str(figures / "r.db"), "--out", str(figures / "r.db")]) == 2
    assert "is a file; give a folder for the figures" in capsys.readouterr().err
    assert cli_main(["plot", "--results", str(figures / "r.db"), "--out", str(out), "--format", "png,gif"]) == 2
    assert "unknown figure format 'gif'; valid figure formats: png, pdf, svg" in capsys.readouterr().err
