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
    assert cli_main(["plot", "--results", str(tmp / "r.db"), "--out", str(tmp / "figs"), "--formats", "png,svg"]) == 0
    return tmp


def test_one_png_per_task_a_grid_compute_bars_and_the_aggregate(figures):
    names = sorted(p.name for p in (figures / "figs").iterdir())
    expected = [f"curves_{e}" for e in ENVS] + ["curves_all", "compute_time", "aggregate"]
    assert names == sorted(f"{n}.{ext}" for n in expected for ext in ("png", "svg"))
    for name in expected:
        image = Image.open(figures / "figs" / f"{name}.png")
        assert image.size[0] > 600 and image.size[1] > 400


def test_curves_are_the_seed_mean_and_std_without_smoothing(figures):
    """The plotted line is exactly the per-episode mean over seeds, and the band ±1 std, in the model's colour."""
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
    std = cell.returns.std(axis=0, ddof=1)
    assert band[:, 1].max() == pytest.approx((cell.returns.mean(axis=0) + std).max())
    assert band[:, 1].min() == pytest.approx((cell.returns.mean(axis=0) - std).min())


def test_colours_are_the_same_on_every_figure(figures):
    with ResultsStore(figures / "r.db", readonly=True) as store:
        cells = summarize(store)
    grid = plots.figure_grid(cells, list(ENVS), ROWS)
    for ax in grid.axes[: len(ENVS)]:
        assert [to_rgb(line.get_color()) for line in ax.get_lines()] == [
            to_rgb(plots.MODEL_STYLES[m]["color"]) for m in MODELS
        ]
    bars = plots.figure_compute(cells, list(ENVS), ROWS).axes[0]
    assert bars.get_yscale() == "log"
    heights = sorted({round(p.get_height(), 9) for p in bars.patches})
    assert heights == [0.1, 1.0, 10.0]
    assert bars.get_title().endswith("in lockstep") and not any(p.get_hatch() for p in bars.patches)


def test_a_cell_pooled_from_several_runs_is_hatched(figures):
    import dataclasses

    with ResultsStore(figures / "r.db", readonly=True) as store:
        cells = summarize(store)
    pooled = [dataclasses.replace(c, run_ids=(c.run_ids[0], 99)) if (c.env, c.model) == ("reacher", "gp") else c
              for c in cells]
    ax = plots.figure_compute(pooled, list(ENVS), ROWS).axes[0]
    hatched = [(round(p.get_x() + p.get_width() / 2), p.get_hatch()) for p in ax.patches if p.get_hatch()]
    assert hatched == [(ENVS.index("reacher"), "///")]  # gp's bar in the reacher group, and only it
    assert "hatched: the sum of runs" in ax.get_title()


def test_env_filter_and_bad_input(figures, capsys):
    out = figures / "one"
    assert cli_main(["plot", "--results", str(figures / "r.db"), "--env", "hopper", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["compute_time.png", "curves_hopper.png"]
    assert cli_main(["plot", "--results", str(figures / "r.db"), "--env", "walker", "--out", str(out)]) == 2
    assert "unknown task 'walker'; valid tasks:" in capsys.readouterr().err
    assert cli_main(["plot", "--results", str(figures / "r.db"), "--env", "half_cheetah", "--out", str(out)]) == 2
    assert "no finished runs" in capsys.readouterr().err
    assert cli_main(["plot", "--results", str(figures / "nope.db"), "--out", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert cli_main(["plot", "--results", str(figures / "r.db"), "--out", str(figures / "r.db")]) == 2
    assert "is a file; give a folder for the figures" in capsys.readouterr().err
    assert cli_main(["plot", "--results", str(figures / "r.db"), "--out", str(out), "--formats", "png,gif"]) == 2
    assert "unknown figure format 'gif'; valid figure formats: png, svg" in capsys.readouterr().err
