"""Figures a paper can use: Figure 1 at a two-column and a one-column width and the ablations' figures, drawn within
their own size in fonts of 6 pt and more, the rows the figures draw (`plot --rows`), and vector PDF and SVG with
their text embedded."""

from __future__ import annotations

import dataclasses
import itertools

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from matplotlib.text import Text
from PIL import Image

from mbrl_mujoco.aggregate import compare_variants
from mbrl_mujoco.cli import main as cli_main
from mbrl_mujoco.commands import plot as plot_command
from mbrl_mujoco.events import EpisodeEvent
from mbrl_mujoco.profiles import variant_family
from mbrl_mujoco.results import ResultsStore
from mbrl_mujoco.statistics import summarize
from mbrl_mujoco.viz import ablations, plots
from mbrl_mujoco.viz.tables import row_label, select_rows

ENVS = ("pendulum", "reacher", "hopper", "inverted_double_pendulum")
MODELS = ("det_nn", "gp", "oracle")
VARIANT = ("det_nn", "planner.horizon=5")
FAITHFUL = [(m, "") for m in MODELS]
SEEDS = [0, 1, 2]
EPISODES = 30


def real_config(env, model, seeds, **overrides):
    """A resolved quick-profile configuration as stored (a variant wherever `overrides` change a setting)."""
    from mbrl_mujoco.config import config_to_dict
    from mbrl_mujoco.profiles import resolve_config

    return config_to_dict(resolve_config(env, model, profile="quick", seeds=seeds, device="cpu", overrides=overrides))


def fill(path):
    """Every task with the three models' own rows, and on two tasks a det_nn variant (planner.horizon=5) with the
    oracle of that variant, which normalises its scores in the aggregate."""
    rng = np.random.default_rng(1)
    with ResultsStore(path) as store:
        for env in ENVS:
            cells = [(m, None) for m in MODELS] + ([(VARIANT[0], "5"), ("oracle", "5")] if env in ENVS[:2] else [])
            for k, (model, horizon) in enumerate(cells):
                cell = {"env": env, "model": model, "backend": "mujoco", "profile": "quick"}
                config = real_config(env, model, SEEDS, **{"planner.horizon": horizon}) if horizon else cell
                run = store.start_run(cell=cell, config=config, seeds=SEEDS)
                for e in range(EPISODES):
                    level = -1000 + (k + 1) * 200 * (1 - np.exp(-e / 5))
                    store.add_episode(run, SEEDS, EpisodeEvent(e, level + rng.normal(0, 30, 3)), wall_s=0.1)
                store.finish_run(run)


@pytest.fixture(autouse=True)
def close_figures():
    """The figures a test builds and inspects are closed after it (pyplot keeps every one open otherwise)."""
    yield
    import matplotlib.pyplot as plt

    plt.close("all")


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    path = tmp_path_factory.mktemp("figures") / "r.db"
    fill(path)
    return path


@pytest.fixture(scope="module")
def cells(store):
    with ResultsStore(store, readonly=True) as s:
        return summarize(s)


def all_rows(cells):
    return list(dict.fromkeys(c.row for c in cells))


def test_the_store_holds_a_variant(cells):
    assert set(all_rows(cells)) == {*FAITHFUL, VARIANT, ("oracle", VARIANT[1])}


def test_figure1_is_a_panel_per_task_with_one_legend_for_the_figure(cells):
    rows = select_rows("faithful", all_rows(cells))
    fig = plots.figure_paper(cells, list(ENVS), rows)
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in panels] == ["Pendulum", "Reacher", "Hopper", "InvertedDoublePendulum"]
    assert fig.axes[0].get_subplotspec().get_gridspec().get_geometry() == (2, 2)  # 4 tasks: 2 × 2, not 3 + 1
    for ax, env in zip(panels, ENVS):
        assert [line.get_label() for line in ax.get_lines()] == [row_label(r) for r in FAITHFUL]
        oracle = ax.get_lines()[-1]
        assert oracle.get_linestyle() == "--"  # the oracle as a dashed reference
        cell = next(c for c in cells if (c.env, c.row) == (env, ("det_nn", "")))
        np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), cell.returns.mean(axis=0))
        assert len(ax.collections) == len(FAITHFUL)  # a ± 1 standard error band per curve
        assert ax.get_legend() is None
    assert len(fig.legends) == 1
    legend = fig.legends[0]
    assert [t.get_text() for t in legend.get_texts()] == [row_label(r) for r in FAITHFUL]
    assert legend.get_title().get_text() == "mean of 3 seeds, band ± 1 standard error; episode 0 is random"


def test_a_curve_of_fewer_episodes_goes_on_dotted_at_the_mean_of_its_planned_ones(cells):
    """As the walkers' oracle, which runs 11 of the learners' 100 episodes: its curve stops, its planned mean goes on."""
    def cut(c):
        if (c.env, c.model) != ("hopper", "oracle"):
            return c
        return dataclasses.replace(c, returns=c.returns[:, :5], curve_mean=c.curve_mean[:5], curve_std=c.curve_std[:5])

    short = [cut(c) for c in cells]
    fig = plots.figure_paper(short, list(ENVS), select_rows("faithful", all_rows(cells)))
    for ax in (ax for ax in fig.axes if ax.get_visible()):
        dotted = [line for line in ax.get_lines() if line.get_linestyle() == ":"]
        if ax.get_title() != "Hopper":
            assert not dotted
            continue
        oracle = next(c for c in short if (c.env, c.model) == ("hopper", "oracle"))
        (line,) = dotted
        assert list(line.get_xdata()) == [4, EPISODES - 1]
        np.testing.assert_allclose(line.get_ydata(), [oracle.curve_mean[1:].mean()] * 2)
        assert line.get_color() == ax.get_lines()[-2].get_color()  # the oracle's own curve, drawn just before
    legend = fig.legends[0]
    assert [t.get_text() for t in legend.get_texts()] == [row_label(r) for r in FAITHFUL]  # no entry of its own
    assert " ".join(legend.get_title().get_text().split()).endswith(  # the title wrapped to the figure's width
        "episode 0 is random; dotted: the planned mean of a row that ran fewer episodes")


def undrawn(fig) -> set[int]:
    """Ids of the tick labels matplotlib keeps but does not draw: those of ticks outside the axis' view."""
    out = set()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            low, high = sorted(axis.get_view_interval())
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                if not low - 1e-9 * (high - low) <= tick.get_loc() <= high + 1e-9 * (high - low):
                    out |= {id(tick.label1), id(tick.label2)}
    return out


def overlaps(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


@pytest.mark.parametrize("name", plots.FIGURE1_WIDTHS)
@pytest.mark.parametrize("selection", ["faithful", "all", "all, a row of one seed"])
def test_figure1_draws_within_its_size_in_fonts_a_paper_takes(cells, name, selection):
    """At the stated width every text and the legend lie inside the figure, no text is under 6 pt, and no two tick
    labels of an axis run into each other; also with every variant, and with a caption that names a row's seeds."""
    if selection.endswith("one seed"):
        cells = [dataclasses.replace(c, returns=c.returns[:1]) if c.row == VARIANT else c for c in cells]
    fig = plots.figure_paper(cells, list(ENVS), select_rows(selection.split(",")[0], all_rows(cells)), name=name)
    width, height = fig.get_size_inches()
    assert width == plots.FIGURE1_WIDTHS[name]
    assert height <= (4.6 if name == "figure1" else 5.0)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox.padded(0.5)  # half a pixel for rounding
    texts = [t for t in fig.findobj(Text) if t.get_visible() and t.get_text() and id(t) not in undrawn(fig)]
    assert texts
    for text in texts:
        extent = text.get_window_extent(renderer)
        assert box.x0 <= extent.x0 and extent.x1 <= box.x1 and box.y0 <= extent.y0 and extent.y1 <= box.y1, (
            f"{text.get_text()!r} at {extent} outside the figure {fig.bbox}")
        assert text.get_fontsize() >= 6, f"{text.get_text()!r} is {text.get_fontsize()} pt"
    legend = fig.legends[0].get_window_extent(renderer)
    assert box.x0 <= legend.x0 and legend.x1 <= box.x1 and box.y0 <= legend.y0 and legend.y1 <= box.y1
    for ax in (ax for ax in fig.axes if ax.get_visible()):
        assert not overlaps(legend, ax.get_window_extent(renderer))
        for axis in (ax.xaxis, ax.yaxis):
            labels = [t.get_window_extent(renderer) for t in axis.get_ticklabels()
                      if t.get_visible() and t.get_text() and id(t) not in undrawn(fig)]
            assert not any(overlaps(a, b) for a, b in itertools.combinations(labels, 2))


def test_an_unknown_figure1_size_is_refused(cells):
    with pytest.raises(ValueError, match="unknown Figure 1 size 'poster'; valid: figure1, figure1_onecolumn"):
        plots.figure_paper(cells, list(ENVS), FAITHFUL, name="poster")


def test_select_rows_by_model_variant_or_label():
    rows = [("det_nn", ""), VARIANT, ("gp", ""), ("oracle", "")]
    assert select_rows("faithful", rows) == [("det_nn", ""), ("gp", ""), ("oracle", "")]
    assert select_rows("all", rows) == rows
    assert select_rows("gp, det_nn:planner.horizon=5", rows) == [VARIANT, ("gp", "")]  # in the rows' order
    assert select_rows("Deterministic NN · planner.horizon=5,Gaussian Process", rows) == [VARIANT, ("gp", "")]
    assert select_rows("det_nn", rows) == [("det_nn", "")]  # a model alone is its own row, not its variants


@pytest.mark.parametrize("spec, message", [
    ("det_nn,walker", "unknown row 'walker'; give 'faithful', 'all' or comma-separated rows as MODEL or "
                      "MODEL:VARIANT (or their label as `table` prints it); valid rows: det_nn, "
                      "det_nn:planner.horizon=5, gp"),
    ("det_nn:ours", "unknown row 'det_nn:ours'"),
    (" , ", "the list of rows is empty"),
])
def test_select_rows_names_what_was_wrong_and_the_valid_rows(spec, message):
    with pytest.raises(ValueError) as err:
        select_rows(spec, [("det_nn", ""), VARIANT, ("gp", "")])
    assert message in str(err.value)


def test_faithful_with_no_faithful_row_says_what_to_give():
    with pytest.raises(ValueError, match=r"no row of the profile's own configuration .*--rows all or a list of: "
                                         r"det_nn:planner.horizon=5"):
        select_rows("faithful", [VARIANT])


def cells_of_reacher(store):
    with ResultsStore(store, readonly=True) as s:
        return [c for c in summarize(s) if c.env == "reacher"]


def legend_labels_of_curves(monkeypatch, argv) -> tuple[list[str], list[str]]:
    """The CLI's rows as the per-task figure of reacher and the aggregate receive them."""
    seen = {}
    figure_curves, figure_aggregate = plots.figure_curves, plots.figure_aggregate

    def curves(cells, env, rows):
        if env == "reacher":
            seen["curves"] = [row_label(c.row) for c in cells if c.env == env]
        return figure_curves(cells, env, rows)

    def aggregate(agg, rows):
        seen["aggregate"] = [row_label(r.row) for r in agg.rows]
        return figure_aggregate(agg, rows)

    monkeypatch.setattr(plots, "figure_curves", curves)
    monkeypatch.setattr(plots, "figure_aggregate", aggregate)
    assert cli_main(argv) == 0
    return seen["curves"], seen["aggregate"]


def test_plot_draws_the_faithful_rows_by_default_and_every_figure_the_same(store, tmp_path, monkeypatch, capsys):
    curves, aggregate = legend_labels_of_curves(
        monkeypatch, ["plot", "--results", str(store), "--out", str(tmp_path / "a")])
    assert curves == [row_label(r) for r in FAITHFUL]
    assert aggregate == ["Deterministic NN", "Gaussian Process"]  # learnt faithful rows only: a 2 × 2 matrix
    out = capsys.readouterr().out
    assert ("figure1 caption: a panel per task, the return per episode: mean of 3 seeds, band ± 1 standard error; "
            "episode 0 is random; the oracle (dashed) plans with the simulator itself") in out
    width, height = Image.open(tmp_path / "a" / "figure1.png").size
    assert width == 7 * 200 and height <= 4.6 * 200  # 7 in wide at 200 dpi, as set: not cropped
    assert Image.open(tmp_path / "a" / "figure1_onecolumn.png").size[0] == 3.3 * 200  # not cropped: its true width
    curves, aggregate = legend_labels_of_curves(
        monkeypatch, ["plot", "--results", str(store), "--out", str(tmp_path / "b"), "--rows", "all"])
    assert curves == [row_label(r) for r in all_rows(cells_of_reacher(store))]
    assert aggregate == ["Deterministic NN", "Gaussian Process"]  # the variants' aggregate is a figure of its own
    assert (tmp_path / "b" / "aggregate_ablations.png").is_file()
    curves, _ = legend_labels_of_curves(
        monkeypatch, ["plot", "--results", str(store), "--out", str(tmp_path / "c"), "--rows",
                      "det_nn:planner.horizon=5,Oracle (simulator)"])
    assert curves == [row_label(VARIANT), "Oracle (simulator)"]
    capsys.readouterr()
    curves, _ = legend_labels_of_curves(
        monkeypatch, ["plot", "--results", str(store), "--out", str(tmp_path / "d"), "--rows", "gp,det_nn"])
    assert curves == ["Deterministic NN", "Gaussian Process"]
    assert "oracle" not in capsys.readouterr().out.split("figure1 caption:")[1].splitlines()[0]


def test_plot_refuses_an_unknown_row_listing_the_valid_ones(store, tmp_path, capsys):
    assert cli_main(["plot", "--results", str(store), "--out", str(tmp_path), "--rows", "det_nn,pets"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mbrl-mujoco plot: error: unknown row 'pets'")
    assert "valid rows: det_nn, det_nn:planner.horizon=5, gp, oracle" in err
    assert not any(tmp_path.iterdir())  # refused before drawing anything


def test_pdf_and_svg_are_vector_files_with_their_text_embedded(store, tmp_path):
    assert cli_main(["plot", "--results", str(store), "--out", str(tmp_path), "--env", "reacher",
                     "--format", "pdf,svg"]) == 0
    # Figure 1 at two widths, the task's curves, compute time, and the variant's: its family, differences, aggregate
    assert sorted(p.suffix for p in tmp_path.iterdir()) == [".pdf"] * 7 + [".svg"] * 7
    pdf = (tmp_path / "figure1.pdf").read_bytes()
    assert pdf.startswith(b"%PDF")
    assert b"/FontFile2" in pdf and b"/Type3" not in pdf  # TrueType embedded (fonttype 42), no Type 3 bitmaps
    assert b"/Subtype /Image" not in pdf  # nothing rasterised
    svg = (tmp_path / "figure1_onecolumn.svg").read_text()
    assert "<path" in svg and "<image" not in svg
    assert 'width="237.6pt"' in svg  # 3.3 in at 72 pt per inch, not cropped
    again = tmp_path / "again"
    assert cli_main(["plot", "--results", str(store), "--out", str(again), "--env", "reacher",
                     "--format", "pdf"]) == 0
    assert (again / "figure1.pdf").read_bytes() == pdf  # no date in the file: regenerating changes nothing


def test_the_command_offers_the_formats_the_figures_write():
    assert plot_command.FORMATS == plots.FIGURE_FORMATS


# -- the ablations: a figure per family, each variant beside its faithful row ------------------------------------


def test_a_variant_belongs_to_the_family_of_what_its_settings_configure():
    assert variant_family("") == ""
    assert variant_family("ours") == "ours"  # a named bundle is a family of its own
    assert variant_family("planner.horizon=5") == "planner"
    assert variant_family("train.val_split=random") == "training"
    assert variant_family("init=glorot_uniform · loss_reduction=sum") == "model"
    assert variant_family("angle=atan2 · variant=gymnasium") == "task"
    assert variant_family("episodes=3") == "run"
    assert variant_family("ours · init=glorot_uniform") == "ours + model"


def test_a_family_is_a_panel_per_model_and_task_with_the_faithful_curve_beside_the_variant(cells):
    figures = dict(ablations.ablation_figures(cells))
    assert list(figures) == ["ablation_planner", "ablation_planner_differences", "aggregate_ablations"]
    fig = figures["ablation_planner"]
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in panels] == ["Deterministic NN\nPendulum", "Oracle (simulator)\nPendulum",
                                                 "Deterministic NN\nReacher", "Oracle (simulator)\nReacher"]
    for ax, (env, model) in zip(panels, itertools.product(ENVS[:2], ("det_nn", "oracle"))):
        by_row = {c.row: c for c in cells if c.env == env}
        faithful, variant = ax.get_lines()
        np.testing.assert_allclose(faithful.get_ydata(), by_row[(model, "")].curve_mean)
        np.testing.assert_allclose(variant.get_ydata(), by_row[(model, VARIANT[1])].curve_mean)
        assert faithful.get_color() == plots.model_style((model, ""))["color"]
        assert len(ax.collections) == 2 and ax.get_legend() is None  # a band each; the figure's legend
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["faithful (in its model's colour)",
                                                                  "planner.horizon=5"]


def marks(ax) -> list[tuple[float, float, float]]:
    """(value, low, high) of each interval mark on a forest plot's axes."""
    out = []
    for container in ax.containers:
        (x,), = [line.get_xdata() for line in container.lines[:1]]
        (low, high), = [segment[:, 0] for segment in container.lines[2][0].get_segments()]
        out.append((x, low, high))
    return out


def test_the_differences_are_the_change_from_the_faithful_row_with_its_interval(cells):
    figures = dict(ablations.ablation_figures(cells))
    learnt, oracle = compare_variants(cells, [VARIANT, ("oracle", VARIANT[1])])
    axes = figures["ablation_planner_differences"].axes
    assert [ax.get_title() for ax in axes] == ["change in mean return,\nPendulum", "change in mean return,\nReacher",
                                               "change in IQM of the\noracle-normalised score"]
    for ax, env in zip(axes, ENVS[:2]):
        expected = [learnt.return_change[env], oracle.return_change[env]]
        np.testing.assert_allclose(marks(ax), [(e.value, e.low, e.high) for e in expected])
    score = learnt.score_change
    np.testing.assert_allclose(marks(axes[2]), [(score.value, score.low, score.high)])  # the oracle has no score
    assert [t.get_text() for t in axes[0].get_yticklabels()] == ["Deterministic NN · planner.horizon=5",
                                                                  "Oracle (simulator) · planner.horizon=5"]
    left, right = figures["aggregate_ablations"].axes
    assert [t.get_text() for t in left.get_yticklabels()] == ["Deterministic NN · planner.horizon=5\n"
                                                              "(Pendulum, Reacher)"]
    improvement = learnt.improvement
    np.testing.assert_allclose(marks(right), [(improvement.value, improvement.low, improvement.high)])


def with_a_second_variant(cells):
    """The store's cells and, on the pendulum only, a second planner variant of det_nn: its panels then differ, so
    each has its own legend."""
    extra = [dataclasses.replace(c, variant="planner.horizon=7 · planner.population=100", returns=c.returns + 50)
             for c in cells if c.row == VARIANT and c.env == "pendulum"]
    return cells + extra


def drawn_outside(fig) -> list[str]:
    """Each text and legend the figure draws beyond its own size (half a pixel allowed for rounding), and each text
    under 6 pt."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox.padded(0.5)
    found = []
    for text in (t for t in fig.findobj(Text) if t.get_visible() and t.get_text() and id(t) not in undrawn(fig)):
        extent = text.get_window_extent(renderer)
        if not (box.x0 <= extent.x0 and extent.x1 <= box.x1 and box.y0 <= extent.y0 and extent.y1 <= box.y1):
            found.append(f"{text.get_text()!r} at {extent}")
        if text.get_fontsize() < 6:
            found.append(f"{text.get_text()!r} in {text.get_fontsize()} pt")
    legends = fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    for legend in legends:
        extent = legend.get_window_extent(renderer)
        if not (box.x0 <= extent.x0 and extent.x1 <= box.x1 and box.y0 <= extent.y0 and extent.y1 <= box.y1):
            found.append(f"a legend at {extent}")
        if any(overlaps(extent, ax.get_window_extent(renderer)) for ax in fig.axes
               if ax.get_visible() and ax.get_legend() is not legend):
            found.append(f"a legend at {extent} over another panel")
    return found


@pytest.mark.parametrize("store_cells", ["the store's", "with a second variant"])
def test_the_ablation_figures_draw_within_their_size(cells, store_cells):
    if store_cells == "with a second variant":
        cells = with_a_second_variant(cells)
    figures = ablations.ablation_figures(cells)
    assert figures
    for name, fig in figures:
        assert fig.get_size_inches()[0] == ablations.WIDTH
        outside = drawn_outside(fig)
        assert not outside, (name, outside)
    if store_cells == "with a second variant":  # the panels show different variants: a legend each
        family = dict(figures)["ablation_planner"]
        assert not family.legends and all(ax.get_legend() for ax in family.axes if ax.get_visible())


def test_plot_draws_the_ablations_of_every_variant_or_of_the_variants_listed(store, tmp_path, monkeypatch):
    assert cli_main(["plot", "--results", str(store), "--out", str(tmp_path / "a")]) == 0  # --rows faithful
    names = {p.stem for p in (tmp_path / "a").iterdir()}
    assert {"ablation_planner", "ablation_planner_differences", "aggregate_ablations"} <= names
    drawn = {}
    figure_family = ablations.figure_family

    def family(cells, name, variants):
        drawn[name] = list(variants)
        return figure_family(cells, name, variants)

    monkeypatch.setattr(ablations, "figure_family", family)
    assert cli_main(["plot", "--results", str(store), "--out", str(tmp_path / "c"), "--rows",
                     "gp,det_nn:planner.horizon=5"]) == 0
    assert drawn == {"planner": [VARIANT]}  # the variant listed, not the oracle's
    assert cli_main(["plot", "--results", str(store), "--out", str(tmp_path / "b"), "--rows", "det_nn,gp"]) == 0
    assert not any(p.stem.startswith(("ablation", "aggregate_ablations")) for p in (tmp_path / "b").iterdir())
