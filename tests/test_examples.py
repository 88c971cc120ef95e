"""The example plugin package, `examples/mbrl_ridge`, without installing it: its model and task named as
`module:Class` keep the contracts and run through bench and table (CI also installs it and runs its own tests)."""

from __future__ import annotations

from pathlib import Path

import pytest
from mbrl_mujoco.tasks import ENTRY_POINTS as TASK_ENTRY_POINTS
from mbrl_mujoco.tasks import task_class
from mbrl_mujoco.viz import plots

from mbrl_mujoco.cli import main as cli_main
from mbrl_mujoco.models import ENTRY_POINTS as MODEL_ENTRY_POINTS
from mbrl_mujoco.models import model_class
from mbrl_mujoco.results import ResultsStore
from mbrl_mujoco.statistics import summarize
from mbrl_mujoco.testing import check_model, check_task

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "mbrl_ridge"
RIDGE = "mbrl_ridge.ridge:Ridge"
POINT_MASS = "mbrl_ridge.point_mass:PointMass"


@pytest.fixture(autouse=True)
def example_on_path(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLE))


def test_the_example_keeps_the_contracts():
    check_task(POINT_MASS)
    check_model(RIDGE, env=POINT_MASS)


def test_the_examples_entry_points_name_its_classes():
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    entry_points = tomllib.loads((EXAMPLE / "pyproject.toml").read_text())["project"]["entry-points"]
    assert entry_points == {MODEL_ENTRY_POINTS: {"ridge": RIDGE}, TASK_ENTRY_POINTS: {"point_mass": POINT_MASS}}
    assert model_class(RIDGE).label == "Ridge regression (example)" and task_class(POINT_MASS).name == "point_mass"


def test_the_example_runs_through_bench_and_table(tmp_path, capsys):
    db = tmp_path / "r.db"
    argv = ["bench", "--envs", f"{POINT_MASS},pendulum", "--models", RIDGE, "--profile", "quick", "--n-seeds", "1",
            "--episodes", "2", "--set", "planner.n_sequences=20", "--workers", "0", "--threads", "1",
            "--device", "cpu", "--results", str(db)]
    assert cli_main(argv) == 0
    capsys.readouterr()
    assert cli_main(["table", "--results", str(db)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert f"| Model | Pendulum | {POINT_MASS} |" in lines
    returns = next(line for line in lines if line.startswith("| Ridge regression (example) · episodes=2"))
    assert returns.count("±") == 2  # a return on each task
    # every row here is a variant (episodes=2): plot's default, the profile's own rows, has none and says so
    assert cli_main(["plot", "--results", str(db), "--out", str(tmp_path / "figs")]) == 2
    assert "no row of the profile's own configuration" in capsys.readouterr().err
    assert cli_main(["plot", "--results", str(db), "--out", str(tmp_path / "figs"), "--rows", "all"]) == 0
    with ResultsStore(db, readonly=True) as store:
        cells = summarize(store)
    fig = plots.figure_curves(cells, POINT_MASS, sorted({(c.model, c.variant) for c in cells}))
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()][0].startswith("Ridge regression (example)")
    assert (tmp_path / "figs" / "curves_mbrl_ridge.point_mass_PointMass.png").is_file()  # a name any disk takes
