"""Results tables in the paper's Table 1 layout (rows: models, columns: tasks), as markdown, LaTeX, CSV or JSON.

Input is `mbrl_mujoco.statistics.summarize`'s list of CellSummary; each (profile, backend) group gets its own tables.
A row is a (model, variant) pair: a model run under settings other than its profile's own is a row of its own,
labelled by what differs ("Gaussian Process · gp_mode=fitted").
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Sequence

from mbrl_mujoco.machine import NOT_RECORDED
from mbrl_mujoco.names import VARIANTS

if TYPE_CHECKING:
    from mbrl_mujoco.statistics import CellSummary

# The statistics and the model registry (torch) are imported inside the functions that need them: `table --help`
# imports this module for FORMATS and SECTIONS.

FORMATS = ("markdown", "latex", "csv", "json")

SECTIONS = {
    "returns": "the paper's Table 1 layout: mean return ± standard error per model and task",
    "seeds": "standard error over the per-seed means and their 95 % bootstrap interval",
    "sample-efficiency": "episodes before the seed mean reaches 80 % of the way from random to the oracle",
    "robustness": "seed-to-seed standard deviation of the per-seed means",
    "compute": "wall-clock per cell and its ratio to det_nn",
    "time-split": "seconds per episode in planning / training / simulation / diagnostics",
    "platform": "where each cell's runs computed: CPU, vector extensions, BLAS, threads (runs that recorded it)",
    "diagnostics": "the models' prediction error, NLL and calibration",
    "diagnostics-vs-return": "each diagnostic's rank correlation with the return (Spearman, Kendall), per task",
    "aggregate": "IQM and mean over tasks of the oracle-normalised scores (two tasks or more)",
    "improvement": "probability that one model's seed beats another's (two tasks or more)",
}
"""`table --section NAME`: the parts of the output, in the order printed (name → what it holds)."""

_KEY_COLUMNS = ("profile", "backend", "engine", "task", "model", "variant", "run_ids", "config_hash", "seeds",
                "episodes", "count")
"""The CSV and JSON columns that say which cell a record is, kept in every section."""
_SECTION_COLUMNS = {
    "returns": ("mean", "se", "best"),
    "seeds": ("se_seed", "ci_low", "ci_high"),
    "sample-efficiency": ("episodes_to_threshold", "threshold_fraction", "random_return", "oracle_return"),
    "robustness": ("robustness",),
    "compute": ("wall_s", "wall_rel_det_nn", "wall_rel_per_seed_episode", "wall_per_episode_s"),
    "time-split": ("time_",),
    "platform": ("platforms",),
    "diagnostics": ("diag_",),
    "diagnostics-vs-return": (),
    "aggregate": ("aggregate_",),
    "improvement": ("p_improvement_over_",),
}
"""Per section, its CSV and JSON columns: those names, or (ending in '_') every column starting with it."""

MODEL_LABELS = {
    "det_nn": "Deterministic NN",
    "det_ensemble": "Deterministic Ensemble",
    "concrete_dropout": "Concrete Dropout NN",
    "anchored_ensemble": "Anchored Ensembling",
    "prob_ensemble": "Probabilistic Ensemble (PETS)",
    "gp": "Gaussian Process",
    "oracle": "Oracle (simulator)",
}
TASK_LABELS = {
    "pendulum": "Pendulum",
    "inverted_pendulum": "InvertedPendulum",
    "inverted_double_pendulum": "InvertedDoublePendulum",
    "reacher": "Reacher",
    "hopper": "Hopper",
    "half_cheetah": "HalfCheetah",
}
REFERENCE_MODELS = ("oracle",)
"""Rows shown for reference below the models and never bolded: the oracle is an upper bound, not a contender."""

TIME_PARTS = ("planning", "training", "simulation", "diagnostics")
"""The loop's wall-clock split per episode (its `timing` names)."""
DIAGNOSTIC_TABLES = {
    "one_step_mse": ("one-step prediction error", "MSE of the predicted next observation, lower is better"),
    "open_loop_mse": ("open-loop prediction error", "MSE after the evaluation horizon (eval_horizon steps, 20 by default) predicted "
                      "open-loop along the executed actions, lower is better"),
    "nll": ("predictive NLL", "Gaussian negative log-likelihood per dimension of the true next observation, "
            "lower is better"),
    "coverage_95": ("calibration", "fraction of true next-observation coordinates inside the predicted 95 % "
                    "interval; 0.95 is calibrated"),
}
"""Diagnostics shown as tables (all diagnostics, training losses included, are in the CSV and JSON)."""

STATISTIC = (
    "mean return over all episodes and seeds ± standard error of that pooled sample, "
    "std(ddof=1)/sqrt(seeds × episodes) (the paper's statistic); best learnt model per task in bold"
)


def model_label(name: str) -> str:
    """The model's label: this table's for a built-in, else the one its class carries (a plugin's `label`)."""
    from mbrl_mujoco.models import model_label as class_label

    return MODEL_LABELS.get(name) or class_label(name)


Row = tuple[str, str]
"""(model, variant) of a table row; variant '' is the profile's own configuration."""


def row_label(row: Row) -> str:
    model, variant = row
    return model_label(model) + (f" · {variant}" if variant else "")


def task_label(name: str) -> str:
    return TASK_LABELS.get(name, name)


ROW_SELECTIONS = {
    "faithful": "the profile's own rows only (variant ''): the paper's models and the oracle",
    "all": "every row, each variant and ablation too",
}
"""`plot --rows`: the named selections; anything else is a list of rows (`select_rows`)."""


def row_names(row: Row) -> tuple[str, str]:
    """The two names a row answers to in a list of rows: `MODEL` or `MODEL:VARIANT`, and its label as `table`
    prints it ("Deterministic NN · ours")."""
    model, variant = row
    return (f"{model}:{variant}" if variant else model), row_label(row)


def select_rows(spec: str, rows: Sequence[Row]) -> list[Row]:
    """The rows of `rows` that `spec` names, in the order of `rows` (so that colours and legends keep the order of
    every other figure): 'faithful', 'all', or a comma-separated list of rows by either of their `row_names`.
    ValueError for a name no row has, listing the valid ones, or for a selection with no row in `rows`."""
    spec = spec.strip()
    if spec == "all":
        return list(rows)
    if spec == "faithful":
        chosen = [r for r in rows if not r[1]]
        if not chosen:
            raise ValueError("no row of the profile's own configuration (variant '') among the rows; give --rows all "
                             "or a list of: " + ", ".join(row_names(r)[0] for r in rows))
        return chosen
    by_name = {name: row for row in rows for name in row_names(row)}
    names = [name.strip() for name in spec.split(",") if name.strip()]
    unknown = [name for name in names if name not in by_name]
    if not names or unknown:
        what = f"unknown row {', '.join(map(repr, unknown))}" if unknown else "the list of rows is empty"
        raise ValueError(f"{what}; give 'faithful', 'all' or comma-separated rows as MODEL or MODEL:VARIANT (or their "
                         "label as `table` prints it); valid rows: " + ", ".join(row_names(r)[0] for r in rows))
    wanted = {by_name[name] for name in names}
    return [r for r in rows if r in wanted]


@dataclass(frozen=True)
class Table:
    """One rendered-independent table: a title, a note, column keys (tasks), rows ((model, variant)) of cell texts.

    `cells[(row, env)]` is (text, bold); the text uses `±` and `×`, which each format renders its own way.
    `section` is its part of the output (a key of SECTIONS; '' for the comparison with the paper).
    """

    title: str
    note: str
    rows: list[Row]
    envs: list[str]
    cells: dict[tuple[Row, str], tuple[str, bool]]
    section: str = ""


PAPER_TABLE1 = {
    "pendulum": {"det_nn": (-424.68, 25.76), "det_ensemble": (-352.50, 22.41), "concrete_dropout": (-315.40, 18.70),
                 "anchored_ensemble": (-407.99, 26.62), "gp": (-417.49, 24.33)},
    "inverted_pendulum": {"det_nn": (-279.52, 39.41), "det_ensemble": (-81.48, 18.98),
                          "concrete_dropout": (-126.17, 29.67), "anchored_ensemble": (-289.99, 40.06),
                          "gp": (-115.58, 34.45)},
    "inverted_double_pendulum": {"det_nn": (-66.19, 2.08), "det_ensemble": (-48.37, 1.82),
                                 "concrete_dropout": (-34.95, 1.67), "anchored_ensemble": (-58.54, 2.03),
                                 "gp": (-53.03, 1.98)},
    "reacher": {"det_nn": (-35.22, 0.54), "det_ensemble": (-34.05, 0.48), "concrete_dropout": (-31.22, 0.35),
                "anchored_ensemble": (-34.58, 0.51), "gp": (-31.80, 0.36)},
    "half_cheetah": {"det_nn": (-80.08, 1.63), "det_ensemble": (-71.32, 1.46), "concrete_dropout": (-27.09, 1.72),
                     "anchored_ensemble": (-81.67, 1.49), "gp": (-78.18, 1.50)},
    "hopper": {"det_nn": (-750.75, 41.27), "det_ensemble": (-601.73, 38.52), "concrete_dropout": (-368.25, 37.50),
               "anchored_ensemble": (-715.41, 38.70), "gp": (-765.24, 43.83)},
}
"""The paper's Table 1 (mean return ± standard error over 5 seeds and all episodes; PyBullet, Gym's pendulum)."""
PAPER_MODELS = tuple(next(iter(PAPER_TABLE1.values())))
"""The paper's five models: rows of the comparison whether they ran or not, and the rows of its ranking. A model
beyond them (the probabilistic ensemble, the oracle) is a row of the returns only where it ran, with — in the
paper's columns."""


def group_cells(cells: Sequence[CellSummary]) -> dict[tuple[str, str], list[CellSummary]]:
    """(profile, backend) → its cells, in the order summarize gave them."""
    groups: dict[tuple[str, str], list[CellSummary]] = {}
    for cell in cells:
        groups.setdefault((cell.profile, cell.backend), []).append(cell)
    return groups


def engines_note(cells: Sequence[CellSummary]) -> str:
    """For a group of cells selected by their faithful engine (`statistics.FAITHFUL`), which engine ran which
    tasks ('; each task on ...'); '' for a group of one backend."""
    by_engine: dict[str, list[str]] = {}
    for cell in cells:
        if cell.engine and task_label(cell.env) not in by_engine.setdefault(cell.engine, []):
            by_engine[cell.engine].append(task_label(cell.env))
    if not by_engine:
        return ""
    return "; each task on the engine of the environment it rebuilds: " + "; ".join(
        f"{engine} for {', '.join(tasks)}" for engine, tasks in by_engine.items())


def best_models(cells: Sequence[CellSummary]) -> set[tuple[Row, str]]:
    """(row, env) of the highest mean return per task among the learnt models' rows (ties all count as best)."""
    best: set[tuple[Row, str]] = set()
    by_env: dict[str, list[CellSummary]] = {}
    for cell in cells:
        if cell.model not in REFERENCE_MODELS:
            by_env.setdefault(cell.env, []).append(cell)
    for env, group in by_env.items():
        top = max(c.mean for c in group)
        best.update((c.row, env) for c in group if c.mean == top)
    return best


def ordered_rows(cells: Sequence[CellSummary]) -> list[Row]:
    """The rows of `cells` in their order, the learnt models' first and the reference rows (oracle) last."""
    rows = list(dict.fromkeys(c.row for c in cells))
    return [r for r in rows if r[0] not in REFERENCE_MODELS] + [r for r in rows if r[0] in REFERENCE_MODELS]


def det_nn_cells(cells: Sequence[CellSummary]) -> dict[tuple[str, str], CellSummary]:
    """(env, variant) → det_nn's cell: the reference of each compute ratio (det_nn of the same variant label, else
    of the profile's own configuration; see `wall_ratio`)."""
    return {(c.env, c.variant): c for c in cells if c.model == "det_nn"}


def wall_ratio(references: dict[tuple[str, str], CellSummary], cell: CellSummary) -> tuple[float | None, bool]:
    """`cell`'s wall-clock over its det_nn reference's, and whether that is per seed and episode, as it is where the
    two ran different numbers of them (a cell still running its seeds, the walkers' oracle's 11 episodes)."""
    ref = references.get((cell.env, cell.variant), references.get((cell.env, "")))
    if ref is None or not ref.wall:
        return None, False
    if (cell.n_seeds, cell.n_episodes) == (ref.n_seeds, ref.n_episodes):
        return cell.wall / ref.wall, False
    return cell.wall / (cell.n_seeds * cell.n_episodes) / (ref.wall / (ref.n_seeds * ref.n_episodes)), True


def build_tables(cells: Sequence[CellSummary]) -> list[Table]:
    """Every table of one (profile, backend) group, in the order they are shown."""
    from mbrl_mujoco.statistics import SAMPLE_EFFICIENCY_FRACTION

    envs = list(dict.fromkeys(c.env for c in cells))
    rows = ordered_rows(cells)
    by_key = {(c.row, c.env): c for c in cells}
    best = best_models(cells)
    profile, backend = cells[0].profile, cells[0].backend
    where = f"profile {profile}, backend {backend}"

    def table(section: str, title: str, note: str, text: Callable[[CellSummary], str], bold: set | None = None) -> Table:
        return Table(title=f"{title} ({where})", note=note, rows=rows, envs=envs,
                     cells={key: (text(c), key in (bold or ())) for key, c in by_key.items()}, section=section)

    references = det_nn_cells(cells)
    first: dict[str, CellSummary] = {}
    for c in cells:
        first.setdefault(c.env, c)
    fraction = round(SAMPLE_EFFICIENCY_FRACTION * 100)
    tables = [
        table("returns", "Returns", f"{STATISTIC}; the oracle is an upper bound, not bolded. Episodes × seeds: "
              + ", ".join(f"{task_label(e)} {c.n_episodes}×{c.n_seeds}" for e, c in first.items())
              + engines_note(cells),
              lambda c: _mean_se(c, cells), best),
        table("seeds", "Over seeds", "standard error of the per-seed mean returns, std(ddof=1)/sqrt(seeds), and a 95 % "
              "percentile bootstrap interval of their mean (scipy.stats.bootstrap, 10000 resamples)",
              lambda c: f"± {_num(c.se_seed)} [{_num(c.ci_low)}, {_num(c.ci_high)}]"),
        # "episodes before" it is also the index of the episode that reaches it, as the store, the curves and
        # --record-episodes count (from 0, the random episode); the published tables keep this wording.
        table("sample-efficiency", "Sample efficiency", f"episodes before the seed-mean return first reaches {fraction} % of the way "
              "from the random policy (mean of episode 0 over all models and seeds) to the oracle (its mean over "
              "episodes 1 onward); — when never reached or without an oracle run",
              lambda c: "—" if c.episodes_to_threshold is None else str(c.episodes_to_threshold)),
        table("robustness", "Robustness", "seed-to-seed standard deviation of the per-seed mean returns (ddof=1); lower is more "
              "robust", lambda c: _num(c.robustness)),
        table("compute", "Compute time", "wall-clock of the whole cell (its seeds run together; the sum over its runs, marked "
              "'in N runs', where its seeds ran separately) and relative to det_nn on the same task (of the same "
              "variant where it ran; 'a seed-episode' where the two ran different numbers of seeds or episodes)",
              lambda c: _wall(c.wall, *wall_ratio(references, c), len(c.run_ids))),
        table("time-split", "Time split", "seconds per episode spent " + " / ".join(TIME_PARTS),
              lambda c: " / ".join(_num(c.timing.get(k, math.nan) / c.n_episodes, sig=True) for k in TIME_PARTS)),
    ]
    if any(p != NOT_RECORDED for c in cells for p in c.platforms):
        tables.append(platform_table(cells, table))
    present = {name for c in cells for name in c.diagnostics}
    for name, (title, note) in DIAGNOSTIC_TABLES.items():
        if name in present:
            tables.append(table("diagnostics", f"Model diagnostics: {title}", f"{note}; measured on each episode before training "
                                "on it, mean over episodes 1 onward and seeds; — where the model reports no variance",
                                lambda c, n=name: _num(c.diagnostics.get(n, math.nan), sig=True)))
    return tables + trust_tables(cells) + aggregate_tables(cells)


def platform_table(cells: Sequence[CellSummary], table: Callable[..., Table]) -> Table:
    """Where each cell computed, as P1, P2, … with the platforms (`machine.describe`) named in the note."""
    names = {p: f"P{i}" for i, p in enumerate(dict.fromkeys(p for c in cells for p in c.platforms if p != NOT_RECORDED), 1)}
    legend = "; ".join(f"{name} = {p}" for p, name in names.items())
    return table("platform", "Platform", f"where the cell's runs computed (CPU [vector extensions]; torch's BLAS, kernels and "
                 f"threads): {legend}; — for runs stored before platforms were recorded",
                 lambda c: ", ".join(names.get(p, "—") for p in c.platforms))


TRUST_NOTE = (
    "rank correlation of the diagnostic's score (higher should be better: {score}) with the return, over points "
    "= (cell, seed): a seed's mean return over all episodes against its median diagnostic over episodes 1 onward; "
    "Spearman's ρ and Kendall's τ-b, [95 % percentile interval] from {resamples} bootstrap resamples of the points; "
    "per task over every cell of the task ('{all_models}') or a model's own variants; '{all_tasks}': the mean of "
    "the per-task coefficients, resampled within each task; (points); — under {min_points} points"
)
SCORE_TEXT = {"one_step_mse": "minus the one-step error", "open_loop_mse": "minus the open-loop error",
              "nll": "minus the NLL", "coverage_95": "minus |95 % coverage − 0.95|"}


def trust_tables(cells: Sequence[CellSummary]) -> list[Table]:
    """'Diagnostics against return' per diagnostic (`trust.diagnostics_against_return`): rows all models, then
    each model; columns the tasks and all tasks."""
    from mbrl_mujoco.trust import ALL_MODELS, ALL_TASKS, MIN_POINTS, RESAMPLES, diagnostics_against_return

    profile, backend = cells[0].profile, cells[0].backend
    tables = []
    for diagnostic, correlations in diagnostics_against_return(cells, reference=REFERENCE_MODELS).items():
        models = list(dict.fromkeys(model for model, _ in correlations))
        envs = [e for e in dict.fromkeys(c.env for c in cells) if any(e == env for _, env in correlations)]
        tables.append(Table(
            title=f"Diagnostics against return: {DIAGNOSTIC_TABLES[diagnostic][0]} (profile {profile}, backend {backend})",
            note=TRUST_NOTE.format(score=SCORE_TEXT[diagnostic], resamples=RESAMPLES, all_models=ALL_MODELS,
                                   all_tasks=ALL_TASKS, min_points=MIN_POINTS),
            rows=[(model, "") for model in models], envs=[*envs, ALL_TASKS],
            cells={((model, ""), env): (_correlation(c), False) for (model, env), c in correlations.items()},
            section=TRUST_SECTION))
    return tables


def _correlation(c) -> str:
    if math.isnan(c.spearman):
        return f"— ({c.n})"
    return (f"ρ {c.spearman:.2f} [{c.spearman_low:.2f}, {c.spearman_high:.2f}], "
            f"τ {c.kendall:.2f} [{c.kendall_low:.2f}, {c.kendall_high:.2f}] ({c.n})")


TRUST_SECTION = "diagnostics-vs-return"


def _trust_section(cells: Sequence[CellSummary]) -> list[dict]:
    if not (rows := trust_records(cells)):
        raise ValueError(f"these runs give no {TRUST_SECTION!r} table ({SECTIONS[TRUST_SECTION]})")
    return rows


def trust_records(cells: Sequence[CellSummary]) -> list[dict]:
    """The coefficients of `trust_tables`, one record per (profile, backend, diagnostic, model, task)."""
    from dataclasses import asdict

    from mbrl_mujoco.trust import diagnostics_against_return

    out = []
    for (profile, backend), group in group_cells(cells).items():
        for diagnostic, correlations in diagnostics_against_return(group, reference=REFERENCE_MODELS).items():
            for (model, task), c in correlations.items():
                record = {"profile": profile, "backend": backend, "diagnostic": diagnostic, "model": model,
                          "task": task, **asdict(c)}
                out.append({k: _finite_or_none(v) for k, v in record.items()})
    return out


AGGREGATE_NOTE = (
    "across tasks (Agarwal et al. 2021): a seed's score is its mean return over all episodes, oracle-normalised, "
    "(return - random) / (oracle - random), with the random policy and oracle of the Sample-efficiency table; "
    "IQM = mean of the middle 50 % of a row's pooled (task, seed) scores (scipy.stats.trim_mean 0.25); "
    "[95 % percentile interval] from a stratified bootstrap (seeds resampled within each task, {resamples} "
    "resamples, seed {seed}); the oracle (1 by construction) is left out"
)


def aggregate_tables(cells: Sequence[CellSummary]) -> list[Table]:
    """'Aggregate over tasks' (rows: the learnt rows; columns: tasks counted, IQM [CI], mean [CI]) and
    'Probability of improvement' (row X, column Y: P(X > Y) [CI]) of one (profile, backend) group; none for a group
    of one task (`aggregate.aggregate_group`)."""
    from mbrl_mujoco.aggregate import aggregate_group

    agg = aggregate_group(cells, reference=REFERENCE_MODELS)
    if agg is None or not agg.rows:
        return []
    where = f"profile {agg.profile}, backend {agg.backend}"
    note = AGGREGATE_NOTE.format(resamples=agg.n_resamples, seed=agg.seed)
    if agg.left_out:
        note += "; left out for want of a normalised score: " + ", ".join(
            f"{row_label(row)} on {task_label(env)} ({why})" for env, row, why in agg.left_out)
    if agg.short_oracles:
        note += "; normalised by an oracle of fewer seeds than the cells it scores: " + ", ".join(
            f"{task_label(env)} ({oracle} of {most} seeds)" for env, (oracle, most) in agg.short_oracles.items())
    columns = ["tasks counted", "IQM [95 % CI]", "mean [95 % CI]"]
    cells_out: dict[tuple[Row, str], tuple[str, bool]] = {}
    # Bold only among the rows counted on the most tasks: a row of fewer tasks (an ablation on one) is not
    # comparable with them.
    most = max(len(r.tasks) for r in agg.rows)
    top = max(r.iqm for r in agg.rows if len(r.tasks) == most)
    for r in agg.rows:
        cells_out[(r.row, columns[0])] = (str(len(r.tasks)), False)
        cells_out[(r.row, columns[1])] = (_interval(r.iqm, r.iqm_low, r.iqm_high),
                                          len(r.tasks) == most and r.iqm == top)
        cells_out[(r.row, columns[2])] = (_interval(r.mean, r.mean_low, r.mean_high), False)
    rows = [r.row for r in agg.rows]
    labels = [row_label(row) for row in rows]
    improvement: dict[tuple[Row, str], tuple[str, bool]] = {}
    for (x, y), imp in agg.improvements.items():
        text = _interval(imp.probability, imp.low, imp.high)
        if len(imp.tasks) < max(len(r.tasks) for r in agg.rows if r.row in (x, y)):
            text += f" ({len(imp.tasks)} tasks)"
        improvement[(x, labels[rows.index(y)])] = (text, False)
    return [
        Table(title=f"Aggregate over tasks ({where})",
              note=note + "; highest IQM in bold, among the rows counted on the most tasks", rows=rows,
              envs=columns, cells=cells_out, section="aggregate"),
        Table(title=f"Probability of improvement ({where})",
              note="P(X > Y) of row X over column Y: the mean over the tasks both ran of the probability that a "
                   "random seed of X scores above a random seed of Y (ties count 1/2; the Mann-Whitney U over n m), on the "
                   "normalised scores, [95 % percentile interval] from a stratified bootstrap resampling each row's "
                   f"seeds within each task ({agg.n_resamples} resamples); P(X > Y) + P(Y > X) = 1; "
                   "(N tasks) where fewer tasks than the rows ran are shared",
              rows=rows, envs=labels, cells=improvement, section="improvement"),
    ]


def aggregate_records(cells: Sequence[CellSummary]) -> list[dict]:
    """Per (profile, backend) group with at least two tasks: its aggregate (`aggregate.aggregate_group`) as a
    record, every number in full precision."""
    from mbrl_mujoco.aggregate import aggregate_group

    out = []
    for group in group_cells(cells).values():
        agg = aggregate_group(group, reference=REFERENCE_MODELS)
        if agg is None:
            continue
        out.append({
            "profile": agg.profile, "backend": agg.backend, "tasks": list(agg.tasks),
            "resamples": agg.n_resamples, "seed": agg.seed, "confidence": 0.95,
            "rows": [{"model": r.row[0], "variant": r.row[1], "tasks": list(r.tasks), "scores": r.n_scores,
                      **{k: _finite_or_none(getattr(r, k))
                         for k in ("iqm", "iqm_low", "iqm_high", "mean", "mean_low", "mean_high")}}
                     for r in agg.rows],
            "improvement": [{"model": x[0], "variant": x[1], "over_model": y[0], "over_variant": y[1],
                             "tasks": list(imp.tasks), "probability": imp.probability, "low": imp.low,
                             "high": imp.high}
                            for (x, y), imp in agg.improvements.items()],
            "left_out": [{"task": env, "model": row[0], "variant": row[1], "reason": why}
                         for env, row, why in agg.left_out],
        })
    return out


def _aggregate_columns(cells: Sequence[CellSummary]) -> dict[tuple[str, str, str, str, str], dict]:
    """(profile, backend, task, model, variant) → the CSV's aggregate columns for that cell's row: its group's
    aggregate of the row (`aggregate_*`) and its P(row > other) (`p_improvement_over_<model>[<variant>]`, _low,
    _high), repeated on each of the row's cells."""
    out = {}
    for record in aggregate_records(cells):
        by_row: dict[tuple[str, str], dict] = {}
        for r in record["rows"]:
            by_row[(r["model"], r["variant"])] = {"aggregate_tasks": len(r["tasks"]),
                                                  **{f"aggregate_{k}": r[k] for k in ("iqm", "iqm_low", "iqm_high",
                                                                                      "mean", "mean_low", "mean_high")}}
        for imp in record["improvement"]:
            name = "p_improvement_over_" + imp["over_model"] + (f"[{imp['over_variant']}]" if imp["over_variant"] else "")
            by_row[(imp["model"], imp["variant"])].update(
                {name: imp["probability"], f"{name}_low": imp["low"], f"{name}_high": imp["high"]})
        for c in cells:
            if (c.profile, c.backend) == (record["profile"], record["backend"]) and c.row in by_row:
                out[(c.profile, c.backend, c.env, c.model, c.variant)] = by_row[c.row]
    return out


def _interval(value: float, low: float, high: float) -> str:
    return f"{_num(value)} [{_num(low)}, {_num(high)}]"


def paper_comparison(cells: Sequence[CellSummary]) -> list[Table]:
    """Our returns beside the paper's Table 1, and each model's rank among the five (ours / the paper's), for the
    tasks of one (profile, backend) group: per task a column for the profile's own configuration ('faithful' on
    the paper profile, 'as profiled' on another) and for each named bundle that ran (VARIANTS: 'ours'), then the
    paper's. Other variants (single-choice ablations) are rows of the other tables, not columns here. A rank needs all five
    models of the variant on the task with all its seeds; else it is —."""
    from mbrl_mujoco.models import LEARNT_MODELS

    envs = [e for e in dict.fromkeys(c.env for c in cells) if e in PAPER_TABLE1]
    ran = {c.model for c in cells}
    models = [m for m in (*LEARNT_MODELS, *REFERENCE_MODELS) if m in PAPER_MODELS or m in ran]
    ours = {(c.model, c.env, c.variant): c for c in cells}
    for c in cells:  # a run of the profile's own configuration that a bundle leaves unchanged is that bundle's too
        for name in c.held:
            ours.setdefault((c.model, c.env, name), c)
    profile, backend = cells[0].profile, cells[0].backend
    returns: dict[tuple[Row, str], tuple[str, bool]] = {}
    ranks: dict[tuple[Row, str], tuple[str, bool]] = {}
    columns, rank_columns = [], []
    for env in envs:
        paper = PAPER_TABLE1[env]
        paper_best = max(paper.values())
        ran = [(m, v) for m, e, v in ours if e == env and (v == "" or v in VARIANTS)]
        variants = sorted({v for m, v in ran if m not in REFERENCE_MODELS} or {v for _, v in ran},
                          key=lambda v: (v != "", v))
        full = max(c.n_seeds for c in cells if c.env == env)
        for variant in variants:
            column = f"{task_label(env)}, {variant or ('faithful' if profile == 'paper' else 'as profiled')}"
            columns.append(column)
            rank_columns.append(column)
            best = best_models([c for (_, e, v), c in ours.items() if e == env and v == variant])
            for model in models:
                c = ours.get((model, env, variant))
                returns[((model, ""), column)] = (_mean_se(c, cells), (c.row, env) in best) if c else ("—", False)
            learnt = {m: ours[(m, env, variant)].mean for m in paper
                      if (m, env, variant) in ours and ours[(m, env, variant)].n_seeds == full}
            for model in paper:
                ranks[((model, ""), column)] = (_ranks(learnt, {k: v[0] for k, v in paper.items()}, model), False)
        column = f"{task_label(env)}, paper"
        columns.append(column)
        for model, (mean, se) in paper.items():
            returns[((model, ""), column)] = (f"{mean:.2f} ± {se:.2f}", paper[model] == paper_best)
    where = f"profile {profile}, backend {backend}"
    return [
        Table(title=f"Returns beside the paper's Table 1 ({where})",
              note=f"{STATISTIC}; the paper's column is its Table 1 (PyBullet tasks, Gym's pendulum), its best "
                   f"model in bold{engines_note(cells)}", rows=[(m, "") for m in models], envs=columns, cells=returns),
        Table(title=f"Ranking of the five models ({where})",
              note="rank by mean return, 1 = best: ours / the paper's; where only some of the five models of the "
                   "variant have run on all the task's seeds (at least two), ranks among those, the paper's "
                   "re-counted among the same (of N); — for a model not ranked",
              rows=[(m, "") for m in PAPER_MODELS], envs=rank_columns, cells=ranks),
    ]


def task_episodes(cells: Sequence[CellSummary], env: str) -> int:
    """The most episodes a cell of the task `env` ran: a cell that stops before them is one of fewer (the walkers'
    oracle), which its return (`_mean_se`) and its curve (`plots.plot_curves`) say."""
    return max(c.n_episodes for c in cells if c.env == env)


def _mean_se(cell: CellSummary, cells: Sequence[CellSummary]) -> str:
    """'mean ± se', flagged with its seed count where the cell has fewer seeds than others on its task (its seeds
    run separately and not all finished yet), and with its episodes where fewer than others' (the walkers' oracle,
    which does not learn, runs only as many as its mean needs)."""
    seeds, episodes = max(c.n_seeds for c in cells if c.env == cell.env), task_episodes(cells, cell.env)
    flags = [f"{cell.n_seeds} of {seeds} seeds"] if cell.n_seeds < seeds else []
    if cell.n_episodes < episodes:
        flags.append(f"{cell.n_episodes} of {episodes} episodes")
    return f"{_num(cell.mean)} ± {_num(cell.se)}" + (f" ({', '.join(flags)})" if flags else "")


def _ranks(ours: dict[str, float], paper: dict[str, float], model: str) -> str:
    """'ours / the paper's' rank of `model` among the models of `ours` (those that ran), the paper's among the
    same models, '(of N)' where they are not all of the paper's; — where `model` did not run; while fewer than two
    ran, '— / ' its rank among all the paper's models."""
    if len(ours) < 2:
        return f"— / {_rank(paper, model)}"
    if model not in ours:
        return "—"
    among = {m: paper[m] for m in ours}
    return f"{_rank(ours, model)} / {_rank(among, model)}" + ("" if len(ours) == len(paper) else f" (of {len(ours)})")


def _rank(means: dict[str, float], model: str) -> int:
    return 1 + sum(value > means[model] for value in means.values())


def _num(value: float, *, sig: bool = False) -> str:
    if value is None or not math.isfinite(value):
        return "—"
    if sig:  # small positive quantities (errors, seconds): three significant digits
        return f"{value:.3g}"
    return f"{value:.2f}"


def _wall(seconds: float, ratio: float | None, per_seed_episode: bool = False, runs: int = 1) -> str:
    text = _seconds(seconds)
    if ratio is not None:
        text += f" ({ratio:.1f}×" if ratio < 10 else f" ({ratio:.0f}×"
        text += " a seed-episode)" if per_seed_episode else ")"
    return text + (f" in {runs} runs" if runs > 1 else "")


def _seconds(seconds: float) -> str:
    if seconds < 100:
        return f"{seconds:.3g} s"
    if seconds < 6000:
        return f"{seconds / 60:.3g} min"
    return f"{seconds / 3600:.3g} h"


# -- formats -------------------------------------------------------------------------------------------------------


def render(cells: Sequence[CellSummary], fmt: str, *, against_paper: bool = False, section: str | None = None) -> str:
    """All tables of `cells` in format `fmt` (one of FORMATS), the paper's Table 1 layout ('returns') of every
    (profile, backend) group first, then each group's other tables; with `section` (a key of SECTIONS) only that
    part, in any format; with `against_paper` (markdown or LaTeX) only the comparison with the paper's Table 1
    (`paper_comparison`)."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown table format {fmt!r}; valid formats: {', '.join(FORMATS)}")
    if section is not None and section not in SECTIONS:
        raise ValueError(f"unknown section {section!r}; valid sections: {', '.join(SECTIONS)}")
    if not cells:
        raise ValueError("no finished runs to tabulate")
    if against_paper and fmt not in ("markdown", "latex"):
        raise ValueError(f"the comparison with the paper is a markdown or latex table, not {fmt}")
    if against_paper and section is not None:
        raise ValueError("--against-paper is a comparison of its own; give it or --section, not both")
    if fmt == "csv":
        return render_csv(cells, section=section)
    if fmt == "json":
        return render_json(cells, section=section)
    render_one = render_markdown if fmt == "markdown" else render_latex
    if against_paper:
        return "\n".join(render_one(t) for group in group_cells(cells).values() for t in paper_comparison(group))
    tables = [t for group in group_cells(cells).values() for t in build_tables(group)]
    if section is not None:
        tables = [t for t in tables if t.section == section]
        if not tables:
            raise ValueError(f"these runs give no {section!r} table ({SECTIONS[section]})")
    else:  # the headline first, before the other tables scroll it away
        tables = [t for t in tables if t.section == "returns"] + [t for t in tables if t.section != "returns"]
    return "\n".join(render_one(t) for t in tables)


def _in_section(column: str, section: str) -> bool:
    return any(column.startswith(name) if name.endswith("_") else column == name for name in _SECTION_COLUMNS[section])


def _section_records(rows: list[dict], section: str) -> list[dict]:
    """`rows` cut to the key columns and `section`'s columns; a row with none of them measured is left out (the
    oracle in the aggregate, a model without the diagnostic)."""
    out = []
    for row in rows:
        values = {k: v for k, v in row.items() if _in_section(k, section)}
        if any(v is not None for v in values.values()):
            out.append({**{k: row[k] for k in _KEY_COLUMNS if k in row}, **values})
    if not out:
        raise ValueError(f"these runs give no {section!r} table ({SECTIONS[section]})")
    return out


def render_markdown(table: Table) -> str:
    header = ["Model"] + [task_label(e) for e in table.envs]
    lines = [f"### {table.title}", "", f"_{table.note}_", "", "| " + " | ".join(header) + " |",
             "| --- |" + " ---: |" * len(table.envs)]
    for key in table.rows:
        row = [row_label(key)]
        for env in table.envs:
            text, bold = table.cells.get((key, env), ("—", False))
            row.append(f"**{text}**" if bold else text)
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def render_latex(table: Table) -> str:
    lines = [
        "\\begin{table*}[!t]",
        f"\\caption{{{_latex_text(table.title)}: {_latex_text(table.note)}.}}",
        "\\begin{center}",
        "\\begin{tabular}{l" + "c" * len(table.envs) + "}",
        "\\textbf{Model} & " + " & ".join(f"\\textbf{{{_latex_text(task_label(e))}}}" for e in table.envs) + " \\\\",
        "\\hline",
    ]
    for key in table.rows:
        if key == next((r for r in table.rows if r[0] in REFERENCE_MODELS), None):
            lines.append("\\hline")  # the reference rows below a rule
        row = [_latex_text(row_label(key))]
        for env in table.envs:
            text, bold = table.cells.get((key, env), ("—", False))
            row.append(_latex_cell(text, bold))
        lines.append(" & ".join(row) + " \\\\")
    lines += ["\\end{tabular}", "\\end{center}", "\\end{table*}"]
    return "\n".join(lines) + "\n"


def _latex_cell(text: str, bold: bool) -> str:
    if text == "—":
        return "---"
    math_text = (text.replace("±", "\\pm").replace("×", "\\times").replace("—", "\\text{---}")
                 .replace(" tasks)", "\\,\\text{tasks})").replace(" min", "\\,\\text{min}").replace(" s", "\\,\\text{s}").replace(" h", "\\,\\text{h}")
                 .replace("%", "\\%"))
    return f"$\\mathbf{{{math_text}}}$" if bold else f"${math_text}$"


def _latex_text(text: str) -> str:
    for raw, escaped in (("\\", "\\textbackslash{}"), ("&", "\\&"), ("%", "\\%"), ("_", "\\_"), ("#", "\\#"),
                         ("±", "$\\pm$"), ("×", "$\\times$"), ("—", "---")):
        text = text.replace(raw, escaped)
    return text


def records(cells: Sequence[CellSummary]) -> list[dict]:
    """One flat record per (profile, backend, task, model), every statistic in full precision (NaN as None)."""
    from mbrl_mujoco.statistics import SAMPLE_EFFICIENCY_FRACTION

    out = []
    for group in group_cells(cells).values():
        best = best_models(group)
        references = det_nn_cells(group)
        for c in group:
            ratio, per_seed_episode = wall_ratio(references, c)
            record = {
                "profile": c.profile, "backend": c.backend, "engine": c.engine or c.backend, "task": c.env,
                "model": c.model, "variant": c.variant,
                "run_ids": list(c.run_ids),
                "config_hash": c.config_hash, "seeds": c.n_seeds, "episodes": c.n_episodes, "count": c.count,
                "mean": c.mean, "se": c.se, "best": (c.row, c.env) in best,
                "se_seed": c.se_seed, "ci_low": c.ci_low, "ci_high": c.ci_high, "robustness": c.robustness,
                "episodes_to_threshold": c.episodes_to_threshold, "threshold_fraction": SAMPLE_EFFICIENCY_FRACTION,
                "random_return": c.random_return, "oracle_return": c.oracle_return,
                "wall_s": c.wall, "wall_rel_det_nn": ratio, "wall_rel_per_seed_episode": per_seed_episode,
                "wall_per_episode_s": c.wall_per_episode, "platforms": list(c.platforms),
                **{f"time_{k}_s": c.timing.get(k) for k in TIME_PARTS},
                **{f"diag_{k}": v for k, v in c.diagnostics.items()},
            }
            out.append({k: _finite_or_none(v) for k, v in record.items()})
    return out


def _finite_or_none(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def render_csv(cells: Sequence[CellSummary], *, section: str | None = None) -> str:
    """`records` as CSV, one line per cell; the aggregate over tasks of the cell's row (`_aggregate_columns`) in
    columns after the cell's own (empty for the oracle and for a group of one task). With `section`, the key
    columns and that section's (`_section_records`); 'diagnostics-vs-return' is a line per coefficient
    (`trust_records`)."""
    if section == TRUST_SECTION:
        rows = _trust_section(cells)
    else:
        extra = _aggregate_columns(cells)
        rows = [{**row, **extra.get((row["profile"], row["backend"], row["task"], row["model"], row["variant"]), {})}
                for row in records(cells)]
    if section not in (None, TRUST_SECTION):
        rows = _section_records(rows, section)
    columns = list(dict.fromkeys(k for row in rows for k in row))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else _csv_value(row[k]) for k in columns})
    return buffer.getvalue()


def _csv_value(value):
    return repr(value) if isinstance(value, float) else value


def render_json(cells: Sequence[CellSummary], *, section: str | None = None) -> str:
    """The statistic, `cells` (`records`), `aggregate` (`aggregate_records`, one entry per group of at least two
    tasks) and `diagnostics_against_return` (`trust_records`). With `section`: {"section": NAME, "cells": the records
    cut to it (`_section_records`)}, the statistic beside the returns; for 'aggregate' and 'improvement',
    {"section": NAME, "aggregate": the records with their `rows` or their `improvement` alone}; for
    'diagnostics-vs-return', {"section": NAME, "diagnostics_against_return": its records}."""
    if section is None:
        out = {"statistic": STATISTIC, "cells": records(cells), "aggregate": aggregate_records(cells),
               "diagnostics_against_return": trust_records(cells)}
    elif section == TRUST_SECTION:
        out = {"section": section, "diagnostics_against_return": _trust_section(cells)}
    elif section in ("aggregate", "improvement"):
        drop = "improvement" if section == "aggregate" else "rows"
        groups = [{k: v for k, v in record.items() if k != drop} for record in aggregate_records(cells)]
        if not groups:
            raise ValueError(f"these runs give no {section!r} table ({SECTIONS[section]})")
        out = {"section": section, "aggregate": groups}
    else:
        out = {"section": section, **({"statistic": STATISTIC} if section == "returns" else {}),
               "cells": _section_records(records(cells), section)}
    return json.dumps(out, indent=2) + "\n"
