"""Figures of how far a model's offline measurements tell its return: each stored diagnostic against the return
(a point per cell and seed, `mbrl_mujoco.trust`), and the calibration of the probabilistic models (the coverage of
central intervals against their nominal level, early and late in a run)."""

from __future__ import annotations

import math
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import NullFormatter  # noqa: E402

from mbrl_mujoco.statistics import CellSummary  # noqa: E402
from mbrl_mujoco.trust import ALL_MODELS, diagnostics_against_return  # noqa: E402
from mbrl_mujoco.viz.tables import REFERENCE_MODELS, Row, row_label, task_label  # noqa: E402

COVERAGE_PREFIX = "coverage_"
AXIS_LABELS = {"one_step_mse": "one-step MSE", "open_loop_mse": "open-loop MSE", "nll": "NLL",
               "coverage_95": "95 % coverage"}
LOG_AXES = ("one_step_mse", "open_loop_mse")
"""Errors span orders of magnitude: drawn on a log axis."""


def figure_diagnostics_against_return(cells: Sequence[CellSummary], rows: Sequence[Row]):
    """A panel per (diagnostic, task): each learnt cell's seeds, their median diagnostic against their mean return,
    coloured by model; the panel's title gives Spearman's ρ over all its points with its interval. None when no
    cell recorded a diagnostic."""
    from mbrl_mujoco.viz.plots import STYLE, model_style

    correlations = diagnostics_against_return(cells, reference=REFERENCE_MODELS)
    if not correlations:
        return None
    learnt = [c for c in cells if c.model not in REFERENCE_MODELS]
    envs = list(dict.fromkeys(c.env for c in learnt))
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(len(correlations), len(envs), figsize=(2.6 * len(envs), 2.2 * len(correlations)),
                                 squeeze=False, constrained_layout=True)
        for i, (diagnostic, table) in enumerate(correlations.items()):
            for j, env in enumerate(envs):
                ax = axes[i, j]
                for cell in (c for c in learnt if c.env == env):
                    values = cell.seed_diagnostics.get(diagnostic)
                    if values is None or not np.isfinite(values).any():
                        continue
                    style = model_style(cell.row, rows)
                    ax.scatter(values, cell.returns.mean(axis=1), s=9, color=style["color"], alpha=0.8,
                               marker="o" if not cell.variant else "^", linewidths=0)
                c = table.get((ALL_MODELS, env))
                if c is not None and not math.isnan(c.spearman):
                    ax.set_title(f"ρ {c.spearman:.2f} [{c.spearman_low:.2f}, {c.spearman_high:.2f}], n {c.n}",
                                 fontsize=8)
                if diagnostic in LOG_AXES and ax.has_data():
                    ax.set_xscale("log")
                    ax.xaxis.set_minor_formatter(NullFormatter())  # a narrow decade would label its minor ticks
                ax.set_xlabel(AXIS_LABELS.get(diagnostic, diagnostic))
                if j == 0:
                    ax.set_ylabel("mean return of a seed")
                if i == 0:
                    ax.annotate(task_label(env), (0.5, 1.22), xycoords="axes fraction", ha="center", fontsize=10)
        models = list(dict.fromkeys(c.row[0] for c in learnt))
        handles = [plt.Line2D([], [], linestyle="", marker="o", color=model_style((m, ""), rows)["color"],
                              label=row_label((m, ""))) for m in models]
        handles.append(plt.Line2D([], [], linestyle="", marker="^", color="#777777", label="a variant (ablation)"))
        fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4), frameon=False)
    return fig


def coverage_levels(cells: Sequence[CellSummary]) -> list[int]:
    """The central-interval levels (percent) whose coverage some cell recorded, ascending."""
    return sorted({int(name[len(COVERAGE_PREFIX):]) for c in cells for name in c.episode_diagnostics
                   if name.startswith(COVERAGE_PREFIX) and np.isfinite(c.episode_diagnostics[name]).any()})


def calibration_curve(cell: CellSummary, levels: Sequence[int], episodes: slice) -> np.ndarray:
    """The mean coverage over seeds and `episodes` at each level `(L,)`, NaN where not recorded."""
    out = []
    for level in levels:
        values = cell.episode_diagnostics.get(f"{COVERAGE_PREFIX}{level}")
        chosen = np.array([]) if values is None else values[:, episodes]
        finite = chosen[np.isfinite(chosen)]
        out.append(finite.mean() if finite.size else math.nan)
    return np.array(out)


def figure_calibration(cells: Sequence[CellSummary], rows: Sequence[Row]):
    """A panel per task: each probabilistic model's (the profile's own configuration) coverage of central intervals
    against their nominal level, over the first and the last third of its planned episodes; the diagonal is a
    calibrated model. None when no cell recorded a coverage."""
    from mbrl_mujoco.viz.plots import STYLE, model_style

    levels = coverage_levels(cells)
    chosen = [c for c in cells if not c.variant and c.model not in REFERENCE_MODELS
              and any(np.isfinite(calibration_curve(c, levels, slice(1, None))))]
    if not chosen:
        return None
    envs = list(dict.fromkeys(c.env for c in chosen))
    nominal = np.array(levels) / 100
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(1, len(envs), figsize=(2.6 * len(envs), 2.8), squeeze=False,
                                 constrained_layout=True)
        for ax, env in zip(axes[0], envs):
            ax.plot([0, 1], [0, 1], color="#999999", linewidth=0.8)
            for cell in (c for c in chosen if c.env == env):
                third = max(1, (cell.n_episodes - 1) // 3)
                color = model_style(cell.row, rows)["color"]
                for episodes, line in ((slice(1, 1 + third), ":"), (slice(-third, None), "-")):
                    ax.plot(nominal, calibration_curve(cell, levels, episodes), linestyle=line, marker="o",
                            markersize=3, color=color)
            ax.set_title(task_label(env))
            ax.set_xlabel("nominal level")
            ax.set_xlim(0, 1)
            ax.set_ylim(0, 1)
            ax.set_aspect("equal")
        axes[0, 0].set_ylabel("coverage")
        models = list(dict.fromkeys(c.model for c in chosen))
        handles = [plt.Line2D([], [], color=model_style((m, ""), rows)["color"], label=row_label((m, "")))
                   for m in models]
        handles += [plt.Line2D([], [], color="#333333", linestyle=":", label="first third of its episodes"),
                    plt.Line2D([], [], color="#333333", linestyle="-", label="last third")]
        fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4), frameon=False)
    return fig


def trust_figures(cells: Sequence[CellSummary], rows: Sequence[Row]) -> list[tuple[str, object]]:
    """(name, figure) of the figures above that `cells` have data for."""
    figures = [("diagnostics_vs_return", figure_diagnostics_against_return(cells, rows)),
               ("calibration", figure_calibration(cells, rows))]
    return [(name, fig) for name, fig in figures if fig is not None]

