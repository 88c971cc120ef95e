"""One episode numbering everywhere: the store's index, from 0, the random first episode. The sample-efficiency
table, the learning curves and `--record-episodes` all give the same number to the same episode."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

from mbrl_mujoco.cli import build_parser
from mbrl_mujoco.events import EpisodeEvent
from mbrl_mujoco.results import ResultsStore
from mbrl_mujoco.statistics import summarize
from mbrl_mujoco.viz import plots
from mbrl_mujoco.viz.record_options import EpisodeSelection
from mbrl_mujoco.viz.tables import render

SEEDS = [0, 1]
# det_nn: random at episode 0, reaches the oracle's level from episode 2 (index 2 in the store)
RETURNS = {"det_nn": [-100.0, -90.0, 0.0, 0.0], "oracle": [-100.0, 0.0, 0.0, 0.0]}


@pytest.fixture
def cells(tmp_path):
    with ResultsStore(tmp_path / "r.db") as store:
        for model, curve in RETURNS.items():
            cell = {"env": "pendulum", "model": model, "backend": "mujoco", "profile": "quick"}
            run = store.start_run(cell=cell, config=cell, seeds=SEEDS)
            for episode, value in enumerate(curve):
                store.add_episode(run, SEEDS, EpisodeEvent(episode, np.full(2, value)), wall_s=1.0)
            store.finish_run(run)
        return summarize(store)


def test_the_table_the_curves_and_the_recorder_count_the_same_episode(cells):
    det_nn = next(c for c in cells if c.model == "det_nn")
    assert det_nn.episodes_to_threshold == 2  # the store's episode 2 is the first at the threshold

    table = render(cells, "markdown")
    efficiency = table.split("### Sample efficiency")[1].split("###")[0]
    assert "mean of episode 0 over all models and seeds" in efficiency  # the random episode is episode 0
    assert "| Deterministic NN | 2 |" in efficiency

    line = plots.figure_curves(cells, "pendulum", [("det_nn", ""), ("oracle", "")]).axes[0].get_lines()[0]
    x, y = line.get_xdata(), line.get_ydata()
    assert x[0] == 0 and y[0] == -100.0  # the random episode is plotted at 0
    assert x[np.flatnonzero(y >= -20)[0]] == 2  # where the table says the threshold is reached

    assert EpisodeSelection.parse("0,2").episodes == {0, 2}  # 0 is the random episode, as in the store
    with pytest.raises(ValueError, match="count from 0"):
        EpisodeSelection.parse("-1")


def test_the_help_says_from_0():
    run = build_parser()._subparsers._group_actions[0].choices["run"]
    text = run.format_help()
    assert "counted from 0 (the random first" in " ".join(text.split())
