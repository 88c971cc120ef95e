"""Figures of the ablations: each variant's learning curve beside the faithful row it departs from, a figure per
family of ablations (`profiles.variant_family`), the differences from the faithful row with their intervals, and
the ablations' aggregate (`aggregate.compare_variants`).

Sized for a two-column paper (7 in wide, PAPER_STYLE's fonts) and written at that size, as Figure 1 is.
"""

from __future__ import annotations

import math
import re
import textwrap
from typing import Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D

from mbrl_mujoco.aggregate import VariantComparison, compare_variants
from mbrl_mujoco.names import VARIANTS
from mbrl_mujoco.profiles import VARIANT_FAMILIES, variant_family
from mbrl_mujoco.statistics import CellSummary
from mbrl_mujoco.viz.plots import PAPER_STYLE, _caption_seeds, curve_band, model_style
from mbrl_mujoco.viz.tables import REFERENCE_MODELS, Row, model_label, row_label, task_label

WIDTH = 7.0
"""Every figure here is a two-column paper's text width, in inches."""
COLUMNS = 3
"""Panels per row of a family's curves: at 7 in, three keep 50 episodes' tick labels apart."""
PANEL_HEIGHT = 1.45
"""Height in inches of a panel with its title and tick labels, its legend aside."""
TITLE_CHARS = 125
"""A title's line at most, in characters: at 7.5 pt a line of them fits the width."""
LINE_HEIGHT = 0.16
"""Height in inches of a legend's line of text at PAPER_STYLE's 6.5 pt, with its spacing."""
TICK_LINE_HEIGHT = 0.11
"""Height in inches of a tick label's line at PAPER_STYLE's 6 pt."""
VARIANT_COLOURS = ("#000000", "#999999", "#882255", "#44AA99")
"""Colours of the variants in a panel, in their order; the faithful row keeps its model's colour (`model_style`)."""
FAMILY_TITLES = {
    "ours": "the bundle `ours` (every choice of the authors back to our earlier reading)",
    "model": "the model's settings",
    "training": "the training's settings",
    "planner": "the planner's settings",
    "task": "the task's options",
    "run": "the run's settings",
}
"""How a figure's title names a family (`profiles.VARIANT_FAMILIES` and the bundles); others by their name."""


def family_title(family: str) -> str:
    return " and ".join(FAMILY_TITLES.get(part, f"the bundle `{part}`") for part in family.split(" + "))


def file_name(family: str) -> str:
    """`ablation_FAMILY`, the family's name as any disk takes it ('ours + model' → ablation_ours_model)."""
    return "ablation_" + re.sub(r"[^A-Za-z0-9]+", "_", family)


def ablated_rows(cells: Sequence[CellSummary], variants: Sequence[Row] | None = None) -> dict[str, list[Row]]:
    """family → its variant rows that share a task with their model's faithful row, in the cells' order:
    `variants` (default: every variant row of `cells`) grouped by `profiles.variant_family`, families in
    `family_order`."""
    faithful = {(c.env, c.model) for c in cells if not c.variant}
    shared = {c.row for c in cells if c.variant and (c.env, c.model) in faithful}
    rows = [r for r in dict.fromkeys(c.row for c in cells) if r in shared and (variants is None or r in variants)]
    families: dict[str, list[Row]] = {}
    for row in rows:
        families.setdefault(variant_family(row[1]), []).append(row)
    return dict(sorted(families.items(), key=lambda item: family_order(item[0])))


def family_order(family: str) -> tuple[int, str]:
    """Figures in this order: the named bundles, then what the settings configure (`profiles.VARIANT_FAMILIES`)."""
    order = (*VARIANTS, *VARIANT_FAMILIES)
    first = family.split(" + ")[0]
    return (order.index(first) if first in order else len(order), family)


def _wrap(text: str, width: int) -> str:
    return textwrap.fill(text, width, break_long_words=False)


def figure_family(cells: Sequence[CellSummary], family: str, variants: Sequence[Row]):
    """Small multiples of one family: a panel per (task, model) with a variant of the family, the faithful row's
    curve in the model's colour and each variant's in VARIANT_COLOURS (seed mean, ± 1 standard error band). One
    legend for the figure where every panel shows the same variants (a bundle), else one under each panel."""
    by_key = {(c.env, c.row): c for c in cells}
    envs = list(dict.fromkeys(c.env for c in cells if c.row in variants))
    models = list(dict.fromkeys(r[0] for r in variants))
    panels = [(env, model, [r for r in variants if r[0] == model and (env, r) in by_key])
              for env in envs for model in models]
    panels = [(env, model, rows) for env, model, rows in panels if rows and (env, (model, "")) in by_key]
    shared = len({tuple(r[1] for r in rows) for _, _, rows in panels}) == 1
    labels = {r: _wrap(r[1], 34) for _, _, rows in panels for r in rows}
    n_rows = math.ceil(len(panels) / COLUMNS)
    columns = math.ceil(len(panels) / n_rows)  # rows of equal length: 4 panels as 2 × 2, not 3 + 1

    def legend_height(rows) -> float:
        return LINE_HEIGHT * (1 + sum(labels[r].count("\n") + 1 for r in rows)) + 0.05

    row_heights = [PANEL_HEIGHT + (0 if shared else max(legend_height(rows) for _, _, rows in
                                                         panels[i * columns:(i + 1) * columns]))
                   for i in range(n_rows)]
    shown = [by_key[(env, r)] for env, model, rows in panels for r in [(model, ""), *rows]]
    title = _wrap(f"Ablations of {family_title(family)}: each variant beside the faithful row, "
                  f"{_caption_seeds(shown)}", TITLE_CHARS)
    extra = 0.3 + 0.12 * title.count("\n") + (legend_height(panels[0][2]) + 0.05 if shared else 0)
    with plt.rc_context(PAPER_STYLE):
        fig, axes = plt.subplots(n_rows, columns, figsize=(WIDTH, sum(row_heights) + extra), layout="constrained",
                                 squeeze=False, height_ratios=row_heights)
        for i, (ax, (env, model, rows)) in enumerate(zip(axes.flat, panels)):
            faithful = by_key[(env, (model, ""))]
            _curve(ax, faithful, "faithful", model_style((model, "")))
            for k, row in enumerate(rows):
                _curve(ax, by_key[(env, row)], labels[row], {"color": VARIANT_COLOURS[k % len(VARIANT_COLOURS)]})
            ax.set_title(model_label(model) + (f"\n{task_label(env)}" if len(envs) > 1 else f", {task_label(env)}"))
            ax.set_xlabel("episode")
            ax.set_ylabel("return" if i % columns == 0 else "")
            ax.xaxis.set_major_locator(plt.MaxNLocator(nbins=6, integer=True))
            ax.yaxis.set_major_locator(plt.MaxNLocator(nbins=5))
            if not shared:
                ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.3), frameon=False, handlelength=1.6,
                          borderaxespad=0.0)
        for ax in list(axes.flat)[len(panels):]:
            ax.set_visible(False)
        if shared:
            one_model = len({model for _, model, _ in panels}) == 1
            handles = [Line2D([], [], **model_style((panels[0][1], ""))) if one_model else
                       Line2D([], [], color="#777777")]
            handles[0].set_label("faithful" if one_model else "faithful (in its model's colour)")
            handles += [Line2D([], [], color=VARIANT_COLOURS[k % len(VARIANT_COLOURS)], label=labels[r])
                        for k, r in enumerate(panels[0][2])]
            fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), COLUMNS), frameon=False)
        fig.suptitle(title, fontsize=7.5)
    return _fit_height(fig)


def _fit_height(fig, *, rounds: int = 3):
    """`fig`, grown in height until everything it draws lies within it: the heights above are estimates, and a
    legend under a panel moves with the panel's height, which constrained layout sets."""
    for _ in range(rounds):
        fig.canvas.draw()
        box = fig.get_tightbbox()  # inches
        width, height = fig.get_size_inches()
        excess = max(0.0, -box.y0) + max(0.0, box.y1 - height)
        if excess < 0.01:
            break
        fig.set_size_inches(width, height + excess + 0.02)
    return fig


def _curve(ax, cell: CellSummary, label: str, style: dict) -> None:
    episodes = np.arange(cell.n_episodes)
    ax.plot(episodes, cell.curve_mean, label=label, linewidth=1.0, **style)
    if cell.n_seeds > 1:
        low, high = curve_band(cell)
        ax.fill_between(episodes, low, high, color=style["color"], alpha=0.12, linewidth=0)


def _forest(ax, estimates: Sequence, rows: Sequence[Row], y: np.ndarray, **marks) -> None:
    """A mark per estimate (None: none) at its row's height with its interval, in the row's model colour."""
    for yi, row, est in zip(y, rows, estimates):
        if est is None:
            continue
        colour = model_style(row)["color"]
        ax.errorbar([est.value], [yi], xerr=[[est.value - est.low], [est.high - est.value]], color=colour,
                    linestyle="none", elinewidth=1.2, capsize=2, **{"marker": "o", "markersize": 3.5, **marks})


def _frame(ax, at: float) -> None:
    """The x range of the marks and `at` (the line of no change), with a margin, so that the line never lies on
    the axes' edge."""
    ends = [x for container in ax.containers for segment in container.lines[2][0].get_segments()
            for x in segment[:, 0]] + [at]
    low, high = min(ends), max(ends)
    pad = 0.08 * (high - low or 1.0)
    ax.set_xlim(low - pad, high + pad)


def _row_labels(comparisons: Sequence[VariantComparison], *, tasks: bool = False) -> list[str]:
    """Each variant's label, with its tasks where asked and its seeds where fewer than its faithful row's."""
    def label(c: VariantComparison) -> str:
        notes = [", ".join(task_label(t) for t in c.tasks)] if tasks else []
        notes += [f"{c.seeds[0]} of {c.seeds[1]} seeds"] if c.seeds[0] != c.seeds[1] else []
        return _wrap(row_label(c.row) + (f" ({'; '.join(notes)})" if notes else ""), 40)

    return [label(c) for c in comparisons]


def _rows_height(labels: Sequence[str]) -> float:
    """Inches for a forest plot's rows: each label's lines, a little more than one line's height apart."""
    return sum(0.1 + TICK_LINE_HEIGHT * (label.count("\n") + 1) for label in labels)


def figure_differences(comparisons: Sequence[VariantComparison], family: str):
    """The family's summary: per variant, the change in mean return against its faithful row on each task (a panel
    per task: returns are not comparable across tasks) and the change in the IQM of the oracle-normalised score
    over the tasks both are scored on, each with its 95 % bootstrap interval over seeds; zero is no change."""
    envs = list(dict.fromkeys(env for c in comparisons for env in c.return_change))
    scored = any(c.score_change is not None for c in comparisons)
    labels = _row_labels(comparisons)
    y = np.arange(len(comparisons))[::-1].astype(float)
    with plt.rc_context(PAPER_STYLE):
        fig, axes = plt.subplots(1, len(envs) + scored, figsize=(WIDTH, _rows_height(labels) + 1.1),
                                 layout="constrained", sharey=True, squeeze=False)
        axes = list(axes.flat)
        rows = [c.row for c in comparisons]
        for ax, env in zip(axes, envs):
            _forest(ax, [c.return_change.get(env) for c in comparisons], rows, y)
            ax.set_title(f"change in mean return,\n{task_label(env)}")
        if scored:
            _forest(axes[-1], [c.score_change for c in comparisons], rows, y)
            axes[-1].set_title("change in IQM of the\noracle-normalised score")
        for ax in axes:
            ax.axvline(0.0, color="#333333", linewidth=0.6)
            _frame(ax, 0.0)
            ax.set_xlabel("variant − faithful")
            ax.grid(axis="y", visible=False)
            ax.xaxis.set_major_locator(plt.MaxNLocator(nbins=4))
        axes[0].set_yticks(y, labels)
        axes[0].set_ylim(-0.6, len(comparisons) - 0.4)
        fig.suptitle(_wrap(f"Ablations of {family_title(family)}: the change from the faithful row, with 95 % "
                           "bootstrap intervals over seeds", TITLE_CHARS), fontsize=7.5)
    return _fit_height(fig)


def figure_ablation_aggregate(comparisons: Sequence[VariantComparison]):
    """The ablations' aggregate: left, per variant, its IQM of the oracle-normalised score (filled) and its faithful
    row's on the same tasks (hollow), each with its stratified-bootstrap 95 % interval; right, P(variant > faithful)
    with its interval, ½ being no difference. Variants in family order, a line between families."""
    scored = sorted((c for c in comparisons if c.variant_iqm is not None),
                    key=lambda c: family_order(variant_family(c.row[1])))
    labels = _row_labels(scored, tasks=True)
    y = np.arange(len(scored))[::-1].astype(float)
    rows = [c.row for c in scored]
    with plt.rc_context(PAPER_STYLE):
        fig, (left, right) = plt.subplots(1, 2, figsize=(WIDTH, _rows_height(labels) + 1.2), layout="constrained",
                                          sharey=True, width_ratios=[1.4, 1.0])
        _forest(left, [c.faithful_iqm for c in scored], rows, y - 0.15, markerfacecolor="white")
        _forest(left, [c.variant_iqm for c in scored], rows, y + 0.15)
        left.set_title("IQM of the oracle-normalised score")
        left.set_xlabel("score (0: random policy, 1: oracle)")
        _forest(right, [c.improvement for c in scored], rows, y)
        right.axvline(0.5, color="#333333", linewidth=0.6)
        right.set_xlim(-0.05, 1.05)
        right.set_xticks([0.0, 0.25, 0.5, 0.75, 1.0], ["0", "0.25", "½", "0.75", "1"])
        right.set_title("P(variant > faithful)")
        right.set_xlabel("probability (½: no difference)")
        families = [variant_family(c.row[1]) for c in scored]
        for ax in (left, right):
            ax.grid(axis="y", visible=False)
            for k in range(1, len(scored)):
                if families[k] != families[k - 1]:
                    ax.axhline(y[k] + 0.5, color="#bbbbbb", linewidth=0.6)
        left.set_yticks(y, labels)
        left.set_ylim(-0.6, len(scored) - 0.4)
        handles = [Line2D([], [], color="#777777", marker="o", markersize=3.5, linestyle="none", label="variant"),
                   Line2D([], [], color="#777777", marker="o", markersize=3.5, markerfacecolor="white",
                          linestyle="none", label="faithful row, on the same tasks")]
        fig.legend(handles=handles, loc="outside lower center", ncols=2, frameon=False)
        fig.suptitle(_wrap("The ablations' aggregate: each variant against its faithful row on the tasks it ran "
                           "(stratified bootstrap over seeds, 95 % intervals; the oracle left out)", TITLE_CHARS),
                     fontsize=7.5)
    return _fit_height(fig)


def ablation_figures(cells: Sequence[CellSummary], variants: Sequence[Row] | None = None) -> list[tuple[str, object]]:
    """(name, figure) of each family of `variants` (default: every variant of `cells` with its faithful row):
    its curves (`ablation_FAMILY`) and differences (`ablation_FAMILY_differences`), then the ablations' aggregate
    (`aggregate_ablations`) where a variant has a normalised score."""
    figures = []
    every = []
    for family, rows in ablated_rows(cells, variants).items():
        comparisons = compare_variants(cells, rows, reference=REFERENCE_MODELS)
        every += comparisons
        figures.append((file_name(family), figure_family(cells, family, rows)))
        figures.append((f"{file_name(family)}_differences", figure_differences(comparisons, family)))
    if any(c.variant_iqm is not None for c in every):
        figures.append(("aggregate_ablations", figure_ablation_aggregate(every)))
    return figures
