"""Figures from the results store: learning curves as in the paper's Figure 1 and compute time (matplotlib, Agg).

Input is `mbrl_mujoco.statistics.summarize`'s list of CellSummary. Every figure gives a model the same colour.
"""

from __future__ import annotations

import math
import re
import textwrap
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")  # files only, no display; set before pyplot is imported
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.ticker import MaxNLocator, NullLocator  # noqa: E402

from mbrl_mujoco.statistics import CellSummary  # noqa: E402
from mbrl_mujoco.viz.tables import Row, row_label, task_episodes, task_label  # noqa: E402

# Okabe-Ito colours (distinguishable with the common colour-vision deficiencies); the oracle in black, dashed.
MODEL_STYLES = {
    "det_nn": {"color": "#E69F00"},
    "det_ensemble": {"color": "#56B4E9"},
    "concrete_dropout": {"color": "#009E73"},
    "anchored_ensemble": {"color": "#CC79A7"},
    "prob_ensemble": {"color": "#D55E00"},
    "gp": {"color": "#0072B2"},
    "oracle": {"color": "#333333", "linestyle": "--"},
}
TICK_LABELS = {"inverted_pendulum": "Inverted\nPendulum", "inverted_double_pendulum": "Inverted\nDoublePendulum"}
"""Two-line tick labels where a task's name is wider than its group of bars."""
_FALLBACK = ["#F0E442", "#999999", "#882255", "#44AA99"]
FIGURE_FORMATS = ("png", "pdf", "svg")
SAVE_METADATA = {"png": {"Software": "mbrl-mujoco"}, "pdf": {"Creator": "mbrl-mujoco", "CreationDate": None},
                 "svg": {"Creator": "mbrl-mujoco", "Date": None}}
"""No date and no library version in a file, so that regenerating an unchanged figure leaves the same bytes."""
VECTOR_RC = {"pdf.fonttype": 42, "svg.fonttype": "path"}
"""PDF embeds its fonts as TrueType (42), so its text stays selectable and a journal's checker accepts it (the
default Type 3 is refused by many); SVG draws each glyph as a path, so the figure looks the same on a machine
without its font (as text elements it would fall back to another font whose wider glyphs can overrun the panels)."""

STYLE = {
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.5,
    "savefig.dpi": 200,
    "savefig.bbox": "tight",
}


VARIANT_LINESTYLES = (":", "-.", (0, (5, 1)), (0, (3, 1, 1, 1, 1, 1)))
"""Line styles of a model's variants in the order they appear (its profile's own configuration is solid)."""


def model_style(row: Row, rows: Sequence[Row] = ()) -> dict:
    """Line style of the row (model, variant): the model's colour (unknown models get fallback colours in the order
    of `rows`), and for a variant other than the profile's own a line style of its own."""
    model, variant = row
    models = list(dict.fromkeys(r[0] for r in rows))
    if model in MODEL_STYLES:
        style = dict(MODEL_STYLES[model])
    else:
        extra = [m for m in models if m not in MODEL_STYLES]
        style = {"color": _FALLBACK[extra.index(model) % len(_FALLBACK)] if model in extra else "#777777"}
    variants = [v for v in dict.fromkeys(r[1] for r in rows) if v]
    if variant:
        index = variants.index(variant) if variant in variants else 0
        style["linestyle"] = VARIANT_LINESTYLES[index % len(VARIANT_LINESTYLES)]
    return style


BAND_ALPHA = 0.10
"""Opacity of a curve's band: light enough that seven overlapping bands leave every line readable."""


def curve_band(cell: CellSummary) -> tuple[np.ndarray, np.ndarray]:
    """The band drawn around a cell's curve: the seed mean ± 1 standard error over seeds, std(ddof=1)/sqrt(seeds),
    per episode `(E,)` each. The standard error, not the standard deviation: the band says how well the seeds pin
    the curve down, so two curves whose bands are apart differ by more than seed noise; seven s.d. bands covered
    one another."""
    se = cell.curve_std / math.sqrt(cell.n_seeds)
    return cell.curve_mean - se, cell.curve_mean + se


def plot_curves(ax, cells: Sequence[CellSummary], env: str, rows: Sequence[Row]) -> None:
    """Seed-mean return per episode with a band of ± 1 standard error over seeds (`curve_band`); no smoothing. A
    cell of fewer episodes than the task's others (the walkers' oracle: it does not learn, so it runs only as many as
    its mean needs) goes on to the task's last episode as a dotted line at the mean of its planned episodes."""
    last = task_episodes(cells, env) - 1
    for row in rows:
        cell = next((c for c in cells if c.env == env and c.row == row), None)
        if cell is None:
            continue
        style = model_style(row, rows)
        episodes = np.arange(cell.n_episodes)  # the store's episode index: 0 is the random episode
        ax.plot(episodes, cell.curve_mean, label=row_label(row), linewidth=1.4, **style)
        if cell.n_seeds > 1:
            low, high = curve_band(cell)
            ax.fill_between(episodes, low, high, color=style["color"], alpha=BAND_ALPHA, linewidth=0)
        if 1 < cell.n_episodes <= last:
            ax.plot([cell.n_episodes - 1, last], [cell.planned_mean] * 2, color=style["color"], linestyle=":")
    n_seeds = sorted({c.n_seeds for c in cells if c.env == env})
    ax.set_title(task_label(env))
    ax.set_xlabel("episode (0: random)")
    ax.set_ylabel("return")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.margins(x=0.01)
    return n_seeds


def _caption_seeds(cells: Sequence[CellSummary]) -> str:
    """What a curve and its band are, e.g. "mean of 5 seeds, band ± 1 standard error"; rows with another seed count
    (a cell whose seeds are still running) are named with theirs."""
    counts = [c.n_seeds for c in cells]
    usual = max(set(counts), key=counts.count)
    text = f"mean of {usual} seed{'s' if usual != 1 else ''}" + (", band ± 1 standard error" if max(counts) > 1 else "")
    several = len({c.env for c in cells}) > 1
    others = {row_label(c.row) + (f" on {task_label(c.env)}" if several else ""): c.n_seeds
              for c in cells if c.n_seeds != usual}
    if others:
        text += " (" + ", ".join(f"{label}: {n} seed{'s' if n != 1 else ''}" for label, n in others.items()) + ")"
    return text


LEGEND_INSIDE = 6
"""Curves up to which a task's figure keeps its legend inside the axes; with more (variants) it goes beside them."""


def figure_curves(cells: Sequence[CellSummary], env: str, rows: Sequence[Row]):
    shown = [row for row in rows if any(c.env == env and c.row == row for c in cells)]
    beside = len(shown) > LEGEND_INSIDE
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(7.4 if beside else 4.6, 3.3), layout="constrained")
        plot_curves(ax, cells, env, rows)
        where = dict(loc="center left", bbox_to_anchor=(1.02, 0.5)) if beside else dict(loc="best")
        ax.legend(frameon=False, title=_caption_seeds([c for c in cells if c.env == env]), title_fontsize=7,
                  **where)
    return fig


def figure_grid(cells: Sequence[CellSummary], envs: Sequence[str], rows: Sequence[Row]):
    """All tasks side by side (up to three per row) with one legend for the figure."""
    columns = min(3, len(envs))
    n_rows = math.ceil(len(envs) / columns)
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(n_rows, columns, figsize=(3.6 * columns, 2.8 * n_rows + 0.5), layout="constrained",
                                 squeeze=False)
        for ax, env in zip(axes.flat, envs):
            plot_curves(ax, cells, env, rows)
        for ax in list(axes.flat)[len(envs):]:
            ax.set_visible(False)
        for ax in axes[:, 1:].flat:
            ax.set_ylabel("")
        handles, labels = _legend_entries(axes.flat)
        fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 6), frameon=False)
        fig.suptitle(f"Learning curves ({_caption_seeds(cells)}, no smoothing; episode 0 is random)", fontsize=10)
    return fig


def _legend_entries(axes) -> tuple[list, list[str]]:
    """(handles, labels) of every curve on `axes`, each label once: one legend for a figure of several panels."""
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    return handles, labels


FIGURE1_WIDTHS = {"figure1": 7.0, "figure1_onecolumn": 3.3}
"""Figure 1's files and their widths in inches: a two-column paper's text width and one column's. Written at exactly
this size (no tight crop), so that placed at 100 % its fonts print at PAPER_STYLE's sizes."""
PAPER_STYLE = {**STYLE, "font.size": 7, "axes.titlesize": 7.5, "axes.labelsize": 7, "legend.fontsize": 6.5,
               "legend.title_fontsize": 6.5, "xtick.labelsize": 6, "ytick.labelsize": 6, "savefig.bbox": "standard",
               "axes.titlepad": 3}
"""Figure 1's sizes in points as printed: 6 pt and above, the smallest a journal accepts."""
PAPER_PANEL_HEIGHT = {"figure1": 1.75, "figure1_onecolumn": 1.45}
"""Height of a panel row in inches."""


def figure_paper(cells: Sequence[CellSummary], envs: Sequence[str], rows: Sequence[Row], *, name: str = "figure1"):
    """The paper's Figure 1: a panel per task (`plot_curves`: the seed mean with a band of ± 1 standard error over
    seeds) and one legend for the figure below the panels, its title saying what line and band are; `name` is a
    key of FIGURE1_WIDTHS, the width it is drawn for. Tasks fill rows of equal length (4 tasks: 2 × 2, not 3 + 1)."""
    if name not in FIGURE1_WIDTHS:
        raise ValueError(f"unknown Figure 1 size {name!r}; valid: {', '.join(FIGURE1_WIDTHS)}")
    width = FIGURE1_WIDTHS[name]
    most = 3 if width > 5 else 2  # panels per row: at one column's width a third would be too narrow to read
    n_rows = math.ceil(len(envs) / most)
    columns = math.ceil(len(envs) / n_rows)
    with plt.rc_context(PAPER_STYLE):
        fig, axes = plt.subplots(n_rows, columns, figsize=(width, n_rows * PAPER_PANEL_HEIGHT[name]),
                                 layout="constrained", squeeze=False)
        for i, (ax, env) in enumerate(zip(axes.flat, envs)):
            plot_curves(ax, cells, env, rows)
            if width < 5:  # "InvertedDoublePendulum" is wider than a panel of one column's figure
                ax.set_title(TICK_LABELS.get(env, task_label(env)))
            ax.set_xlabel("episode" if i + columns >= len(envs) else "")  # below the lowest panel of each column
            ax.set_ylabel("return" if i % columns == 0 else "")
            # plot_curves' automatic ticks crowd a narrow panel until the labels of 50 episodes run together
            ax.xaxis.set_major_locator(MaxNLocator(nbins=6 if width > 5 else 4, integer=True))
            ax.yaxis.set_major_locator(MaxNLocator(nbins=5))
        for ax in list(axes.flat)[len(envs):]:
            ax.set_visible(False)
        for line in (line for ax in axes.flat for line in ax.get_lines()):
            line.set_linewidth(1.0)
        handles, labels = _legend_entries(axes.flat)
        # a variant's label (--rows all) can be wider than the figure: broken between words
        labels = [textwrap.fill(label, 45 if width > 5 else 40, break_long_words=False) for label in labels]
        title = textwrap.fill(figure1_caption(cells, envs), 110 if width > 5 else 55, break_long_words=False)
        # as many legend columns as fit the figure's width, measured: the labels' lengths vary with the rows shown
        renderer = fig.canvas.get_renderer()
        for ncols in range(3 if width > 5 else 2, 0, -1):
            legend = fig.legend(handles, labels, loc="outside lower center", ncols=ncols, frameon=False, title=title,
                                handlelength=2.2, columnspacing=1.2)
            if ncols == 1 or legend.get_window_extent(renderer).width < fig.bbox.width:
                break
            legend.remove()
        # the panels keep their height whatever the legend's: the figure grows by the legend's measured height
        legend_height = legend.get_window_extent(renderer).height / fig.dpi
        fig.set_size_inches(width, n_rows * PAPER_PANEL_HEIGHT[name] + legend_height + 0.1)
    return fig


def figure1_caption(cells: Sequence[CellSummary], envs: Sequence[str]) -> str:
    """What Figure 1's curves are, for its legend's title and the caption the plot command prints."""
    shown = [c for c in cells if c.env in envs]
    short = any(c.n_episodes < task_episodes(shown, c.env) for c in shown)
    return (f"{_caption_seeds(shown)}; episode 0 is random"
            + ("; dotted: the planned mean of a row that ran fewer episodes" if short else ""))


TIME_TICKS = ((1, "1 s"), (10, "10 s"), (60, "1 min"), (600, "10 min"), (3600, "1 h"), (36_000, "10 h"),
              (360_000, "100 h"), (3_600_000, "1000 h"))
"""The compute figure's tick marks (seconds, label): round durations a reader knows, about a decade apart."""

VARIANT_MARKERS = ("s", "^", "D", "v")
"""Markers of a model's variants in the compute figure, in the order they appear (its own configuration: a dot)."""


def time_ticks(low: float, high: float) -> list[tuple[float, str]]:
    """The TIME_TICKS that frame [low, high] seconds: the last at or below `low` through the first at or above
    `high` (the end ticks where the data lie beyond them)."""
    first = max([i for i, (s, _) in enumerate(TIME_TICKS) if s <= low], default=0)
    last = min([i for i, (s, _) in enumerate(TIME_TICKS) if s >= high], default=len(TIME_TICKS) - 1)
    return list(TIME_TICKS[first : last + 1])


def figure_compute(cells: Sequence[CellSummary], envs: Sequence[str], rows: Sequence[Row]):
    """Wall-clock time of each cell (all its seeds and episodes), a mark per model beside the others within its
    task's column, on a log axis ticked in named durations (`TIME_TICKS`). A cell pooled from runs of a few seeds
    each is a hollow mark: its time is the sum of those runs'."""
    variants = [v for v in dict.fromkeys(r[1] for r in rows) if v]
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(max(4.6, 1.3 * len(envs) + 1.2), 3.6), layout="constrained")
        step = 0.7 / max(1, len(rows))
        walls = [c.wall for c in cells if c.env in envs and c.wall > 0]
        for i, row in enumerate(rows):
            style = model_style(row, rows)
            marker = VARIANT_MARKERS[variants.index(row[1]) % len(VARIANT_MARKERS)] if row[1] else "o"
            for j, env in enumerate(envs):
                cell = next((c for c in cells if c.env == env and c.row == row), None)
                if cell is None or not cell.wall > 0:
                    continue
                ax.plot([j + (i - (len(rows) - 1) / 2) * step], [cell.wall], marker=marker, markersize=6,
                        color=style["color"], markerfacecolor="none" if cell.pooled else style["color"],
                        linestyle="none")
        ax.set_yscale("log")
        low, high = min(walls, default=1.0), max(walls, default=1.0)
        ticks = time_ticks(low, high)
        ax.set_yticks([s for s, _ in ticks], [label for _, label in ticks])
        ax.yaxis.set_minor_locator(NullLocator())  # the named ticks only: no "3 × 10¹"
        ax.set_ylim(min(low, ticks[0][0]) / 1.5, max(high, ticks[-1][0]) * 1.5)
        ax.set_xticks(np.arange(len(envs)), [TICK_LABELS.get(e, task_label(e)) for e in envs])
        ax.set_xlim(-0.5, len(envs) - 0.5)
        ax.set_ylabel("wall-clock per cell (log scale)")
        pooled = any(c.pooled for c in cells)
        ax.set_title("Compute time of a cell: all its seeds and episodes"
                     + ("\n(hollow: the sum of runs of a few seeds each)" if pooled else ", seeds in lockstep"))
        ax.grid(axis="x", visible=False)
        handles = [Line2D([], [], marker=VARIANT_MARKERS[variants.index(r[1]) % len(VARIANT_MARKERS)] if r[1] else "o",
                          color=model_style(r, rows)["color"], linestyle="none") for r in rows]
        fig.legend(handles, [row_label(r) for r in rows], loc="outside lower center", ncols=min(3, len(rows)),
                   frameon=False)
    return fig


def figure_aggregate(agg, rows: Sequence[Row]):
    """The aggregate over tasks of one group (`aggregate.GroupAggregate`): left, each learnt row's IQM of the
    normalised scores with its stratified-bootstrap 95 % interval (a horizontal interval per row, in the model's
    colour); right, the probability-of-improvement matrix P(row > column) as a heatmap with its numbers. A row
    scored on fewer tasks than the widest says on how many, as its IQM is over those alone (the table's "tasks
    counted" names none either); the matrix, over the tasks each pair shares, takes the plain labels."""
    widest = max(len(r.tasks) for r in agg.rows)
    scored = len({task for r in agg.rows for task in r.tasks})
    names = [row_label(r.row) for r in agg.rows]
    labels = [name + ("" if len(r.tasks) == widest else f" ({len(r.tasks)} of {scored} tasks)")
              for name, r in zip(names, agg.rows)]
    n = len(agg.rows)
    with plt.rc_context(STYLE):
        fig, (left, right) = plt.subplots(1, 2, figsize=(4.0 + 0.55 * n + 3.2, 0.45 * n + 1.8), layout="constrained",
                                          width_ratios=[1.0, max(1.0, 0.25 * n)])
        y = np.arange(n)[::-1]
        for yi, r in zip(y, agg.rows):
            style = model_style(r.row, rows)
            left.hlines(yi, r.iqm_low, r.iqm_high, color=style["color"], linewidth=6, alpha=0.45,
                        linestyles=style.get("linestyle", "-") if r.row[1] else "-")
            left.plot([r.iqm], [yi], marker="|", markersize=14, markeredgewidth=2, color=style["color"],
                      linestyle="none")
        left.set_yticks(y, labels)
        left.set_xlabel("IQM of the oracle-normalised score")
        left.axvline(0.0, color="#999999", linewidth=0.6)
        left.axvline(1.0, color="#333333", linewidth=0.6, linestyle="--")
        left.grid(axis="y", visible=False)
        left.set_title(f"IQM with 95 % stratified-bootstrap interval ({agg.n_resamples} resamples)")
        matrix = np.full((n, n), np.nan)
        for i, x in enumerate(agg.rows):
            for j, other in enumerate(agg.rows):
                imp = agg.improvements.get((x.row, other.row))
                if imp is not None:
                    matrix[i, j] = imp.probability
        image = right.imshow(np.ma.masked_invalid(matrix), cmap="RdBu", vmin=0.0, vmax=1.0)
        for i in range(n):
            for j in range(n):
                if np.isfinite(matrix[i, j]):
                    right.text(j, i, f"{matrix[i, j]:.2f}", ha="center", va="center", fontsize=7,
                               color="white" if abs(matrix[i, j] - 0.5) > 0.3 else "black")
        right.set_xticks(np.arange(n), names, rotation=35, ha="right")
        right.set_yticks(np.arange(n), names)
        right.grid(False)
        right.set_xlabel("Y")
        right.set_ylabel("X")
        right.set_title("P(X > Y), mean over shared tasks")
        fig.colorbar(image, ax=right, shrink=0.8)
        fig.suptitle(f"Aggregate over {scored} tasks (profile {agg.profile}, backend {agg.backend}; "
                     "the oracle left out)", fontsize=10)
    return fig


def write_figures(cells: Sequence[CellSummary], out: Path, *, rows: Sequence[Row] | None = None,
                  variants: Sequence[Row] | None = None, formats: Sequence[str] = ("png",),
                  prefix: str = "") -> list[Path]:
    """The figures of one (profile, backend) group. Of `rows` (default: every row of `cells`): Figure 1 at two
    widths (`figure_paper`, FIGURE1_WIDTHS), per-task learning curves, the all-task grid, the compute marks, (two
    tasks or more) the aggregate over tasks of their faithful rows (`figure_aggregate`; of them all where no learnt
    model's is among them), and where the cells recorded them the diagnostics against return and the calibration
    (`trust_figures`). Of `variants` (default: every variant of `cells`), each beside its model's faithful row: a
    figure per family of ablations and its differences, and the ablations' aggregate (`ablations`)."""
    from mbrl_mujoco.aggregate import aggregate_group
    from mbrl_mujoco.viz.ablations import ablation_figures
    from mbrl_mujoco.viz.tables import REFERENCE_MODELS
    from mbrl_mujoco.viz.trust_figures import trust_figures

    every = cells
    rows = list(dict.fromkeys(c.row for c in cells)) if rows is None else list(rows)
    cells = [c for c in cells if c.row in rows]
    envs = list(dict.fromkeys(c.env for c in cells))
    rows = [r for r in rows if any(c.row == r for c in cells)]
    written = []

    def save(figures, style=STYLE) -> None:
        """Each (name, figure) in each format, then closed: a group's twenty figures are never open at once."""
        for name, fig in figures:
            for fmt in formats:
                path = out / f"{prefix}{name}.{fmt}"
                # savefig reads dpi, bbox and font embedding from the rc in force when it runs
                with plt.rc_context({**style, **VECTOR_RC}):
                    fig.savefig(path, metadata=SAVE_METADATA[fmt])
                written.append(path)
            plt.close(fig)

    # Figure 1 and the ablations are written at the width they are drawn for
    save([(name, figure_paper(cells, envs, rows, name=name)) for name in FIGURE1_WIDTHS], PAPER_STYLE)
    # A file name any disk takes, also for a task given as module:Class.
    save([(f"curves_{re.sub(r'[^A-Za-z0-9_.-]', '_', env)}", figure_curves(cells, env, rows)) for env in envs])
    if len(envs) > 1:
        save([("curves_all", figure_grid(cells, envs, rows))])
    save([("compute_time", figure_compute(cells, envs, rows))])
    # the paper's models only: the variants have an aggregate of their own, against their faithful rows
    faithful = [c for c in cells if not c.variant]
    if all(c.model in REFERENCE_MODELS for c in faithful):  # no learnt model's own row among the rows: them all
        faithful = cells
    agg = aggregate_group(faithful, reference=REFERENCE_MODELS)
    if agg is not None and agg.rows:  # a group of two tasks or more
        save([("aggregate", figure_aggregate(agg, rows))])
    save(trust_figures(cells, rows))
    save(ablation_figures(every, variants), PAPER_STYLE)
    return written
