"""`mbrl-mujoco trust`: rank models on a task in minutes, without the MBRL loop (`mbrl_mujoco.trust_test`)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass

from mbrl_mujoco.commands import markdown_table, positive_int, seed_list
from mbrl_mujoco.config import PROFILES

HELP = ("rank models on a task without the MBRL loop: fitted along a fixed reference run, scored on a held-out one "
        "(prediction errors, NLL, calibration, and how the model ranks the planner's candidate sequences)")

LABELS = {"one_step_mse": "one-step MSE", "horizon_mse": "horizon MSE", "nll": "NLL", "coverage_95": "95 % coverage",
          "ranking_rho": "ranking ρ", "regret": "regret"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--envs", "--env", dest="envs", required=True, metavar="LIST",
                        help="the task, or comma-separated tasks (with --results, also their agreement across tasks)")
    parser.add_argument("--models", default="all", metavar="LIST|all",
                        help="comma-separated learnt models (built-in, plugin or module:Class), or 'all' (default)")
    parser.add_argument("--profile", default="quick", choices=PROFILES, help="paper or quick (default: quick)")
    seeds = parser.add_mutually_exclusive_group()
    seeds.add_argument("--n-seeds", type=positive_int, default=5, help="seeds 0 … N−1, in lockstep (default: 5)")
    seeds.add_argument("--seeds", type=seed_list, default=None, metavar="LIST", help="these seeds instead")
    parser.add_argument("--data", default=None, metavar="DIR",
                        help="keep the reference and held-out runs here and reuse them (default: make them anew)")
    parser.add_argument("--results", default=None, metavar="STORE",
                        help="also compare the ranking with this store's closed-loop returns on each task")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a setting of the reference runs and the models where they read it, e.g. "
                             "--set buffer_size=500")
    parser.add_argument("--scores", action="append", default=None, metavar="REPORT",
                        help="the models' scores (and timings) from an earlier `trust --format json` report instead "
                             "of fitting them anew, to set them against a store again; more than once, a task's "
                             "models from the reports that hold them")
    parser.add_argument("--threads", type=positive_int, default=None, help="torch threads (default: torch's)")
    parser.add_argument("--format", choices=("markdown", "json"), default="markdown", help="output (default: markdown)")


def main(args: argparse.Namespace) -> int:
    from mbrl_mujoco.commands.bench import parse_names
    from mbrl_mujoco.config import parse_set
    from mbrl_mujoco.grid import set_threads
    from mbrl_mujoco.models import LEARNT_MODELS, model_class
    from mbrl_mujoco.results import ResultsStore, StoreError
    from mbrl_mujoco.tasks import TASK_NAMES, task_class
    from mbrl_mujoco.trust_test import run_trust_test

    try:
        envs = parse_names(args.envs, TASK_NAMES, "task", other=task_class)
        models = parse_names(args.models, LEARNT_MODELS, "model", other=model_class)
        if "oracle" in models:
            raise ValueError("the oracle is the truth the trust test scores against; give learnt models")
        if args.scores is not None:
            given = [flag for flag, value in (("--data", args.data), ("--set", args.overrides),
                                              ("--seeds", args.seeds)) if value]
            if given:
                raise ValueError(f"--scores reads scores fitted before; {', '.join(given)} would change only a fit")
            saved = saved_scores(args.scores, envs, models)
        closed_loop = {}
        if args.results is not None:
            with ResultsStore(args.results, readonly=True) as store:
                closed_loop = {env: closed_loop_returns(store, env, args.profile, models) for env in envs}
        overrides = parse_set(args.overrides)
        if args.threads:
            set_threads(args.threads)
        tasks = {}
        for env in envs:
            if args.scores is None:
                tic = time.perf_counter()
                scores, timing = run_trust_test(env, models, profile=args.profile,
                                                seeds=args.seeds or tuple(range(args.n_seeds)), data_dir=args.data,
                                                overrides=overrides)
                timing = {**timing, "total": time.perf_counter() - tic}
            else:
                scores, timing = saved[env]
            tasks[env] = TaskResult(scores, timing, closed_loop.get(env))
    except (ValueError, StoreError) as err:
        print(f"mbrl-mujoco trust: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return 130
    print(render(tasks, args.format))
    return 0


@dataclass(frozen=True)
class TaskResult:
    """One task's trust test: each model's scores, the seconds it took, and each model's closed-loop return per
    seed (`(S,)`, the mean over its episodes; None without a store)."""

    scores: list
    timing: dict[str, float]
    closed_loop: dict[str, np.ndarray] | None

    @property
    def closed_loop_means(self) -> dict[str, float] | None:
        return None if self.closed_loop is None else {m: float(r.mean()) for m, r in self.closed_loop.items()}


def saved_scores(paths: list[str], envs, models) -> dict[str, tuple[list, dict[str, float]]]:
    """env → (each model's `ModelScores`, the timings) of `envs` and `models` in the JSON reports at `paths` (`render`
    with "json": its scores per seed). A task's models may come from several reports (a task fitted a few models at
    a time), each model from one; the task's timings are then the sums of theirs, as if fitted in one call."""
    reports = []
    for path in paths:
        try:
            with open(path, encoding="utf-8") as f:
                reports.append((path, json.load(f)["tasks"]))
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise ValueError(f"--scores {path}: not a report of `mbrl-mujoco trust --format json` ({err})") from None
    out = {}
    for env in envs:
        held = [(path, report[env]) for path, report in reports if env in report]
        if not held:
            tasks = ", ".join(dict.fromkeys(e for _, report in reports for e in report)) or "none"
            raise ValueError(f"--scores {', '.join(paths)} has no trust test of {env} (it has: {tasks})")
        found: dict[str, tuple[str, dict]] = {}
        timing: dict[str, float] = {}
        for path, task in held:
            entries = [e for e in task.get("models", []) if e.get("model") in models]
            for entry in entries:
                if entry["model"] in found:
                    raise ValueError(f"--scores: {entry['model']} on {env} is in both {found[entry['model']][0]} "
                                     f"and {path}")
                found[entry["model"]] = path, entry
            for key, seconds in (task.get("timing_s", {}) if entries else {}).items():
                timing[key] = timing.get(key, 0.0) + seconds
        missing = [m for m in models if m not in found]
        if missing:
            have = ", ".join(dict.fromkeys(str(e.get("model")) for _, task in held for e in task.get("models", [])))
            raise ValueError(f"--scores {', '.join(path for path, _ in held)} has no scores of {', '.join(missing)} "
                             f"on {env} (it has: {have or 'none'})")
        try:
            out[env] = [_model_scores(found[m][1]) for m in models], timing
        except (KeyError, TypeError, AttributeError, ValueError) as err:
            raise ValueError(f"--scores: {env} has no scores per seed of each model ({err!r}); only reports of this "
                             f"version of `mbrl-mujoco trust --format json` hold them") from None
    return out


def _model_scores(saved: dict):
    """A model's `ModelScores` from its entry in a JSON report (null for NaN)."""
    import numpy as np

    from mbrl_mujoco.trust_test import ModelScores

    per_seed = {d: {k: np.array([math.nan if v is None else v for v in values], dtype=float)
                    for k, values in by_score.items()} for d, by_score in saved["per_seed"].items()}
    return ModelScores(saved["model"], per_seed, saved["fit_s"], saved["score_s"])


def closed_loop_returns(store, env: str, profile: str, models) -> dict[str, np.ndarray]:
    """Each model's return per seed on `env` in `store` (its profile's own configuration, on MuJoCo, the engine the
    trust test fits on; the mean over the episodes, whose mean over seeds is the paper's statistic), for the models
    that ran."""
    from mbrl_mujoco.statistics import summarize

    cells = [c for c in summarize(store, profile=profile, backend="mujoco")
             if c.env == env and not c.variant and c.model in models]
    if not cells:
        raise ValueError(f"{store.path} has no finished {profile} run of {env} on mujoco for {', '.join(models)}")
    return {c.model: c.returns.mean(axis=1) for c in cells}


def _compared(scores, closed_loop, data_set: str, score: str) -> list:
    """The models of `scores` that have a closed-loop return and the score on `data_set`."""
    return [m for m in scores if m.model in closed_loop and not math.isnan(m.mean(data_set, score))]


def agreement(scores, closed_loop: dict[str, float], data_set: str = "late", env: str | None = None
              ) -> dict[str, dict]:
    """Per score, over the models that have it and a closed-loop mean: Kendall's τ-b between their ranking by it
    and by their closed-loop mean return, whether its best model is their closed-loop best, and whether it is the
    best of them in the paper's Table 1 (None where the paper did not run `env` or these models)."""
    from mbrl_mujoco.trust import kendall
    from mbrl_mujoco.trust_test import HIGHER_IS_BETTER
    from mbrl_mujoco.viz.tables import PAPER_TABLE1

    paper = PAPER_TABLE1.get(env, {})

    out = {}
    for score, higher in HIGHER_IS_BETTER.items():
        common = _compared(scores, closed_loop, data_set, score)
        if higher is None or len(common) < 2:
            continue
        returns = [closed_loop[m.model] for m in common]
        goodness = [m.mean(data_set, score) * (1 if higher else -1) for m in common]
        best = max(range(len(common)), key=goodness.__getitem__)
        in_paper = [m.model for m in common if m.model in paper]
        papers_best = max(in_paper, key=lambda m: paper[m][0]) if len(in_paper) == len(common) else None
        out[score] = {"kendall_tau": float(kendall(goodness, returns)[0]), "models": len(common),
                      "picks": common[best].model, "picks_the_best": returns[best] == max(returns),
                      "picks_papers_best": None if papers_best is None else common[best].model == papers_best}
    return out


def across_tasks(tasks: dict[str, TaskResult]) -> dict[str, dict[str, dict]]:
    """data set → score → over the tasks with a closed loop: the mean Kendall τ with its 95 % interval from
    resampling the seeds within each task (`trust.kendall_over_tasks` says why the seeds and not the tasks), the
    tasks, on how many the score picks the closed loop's best, and on how many of those the paper ran the paper's
    best."""
    import numpy as np

    from mbrl_mujoco.trust import kendall_over_tasks
    from mbrl_mujoco.trust_test import DATA_SETS, HIGHER_IS_BETTER

    compared = {env: t for env, t in tasks.items() if t.closed_loop}
    out: dict[str, dict[str, dict]] = {}
    for data_set in DATA_SETS:
        per_task = {env: agreement(t.scores, t.closed_loop_means, data_set, env) for env, t in compared.items()}
        for score in dict.fromkeys(k for a in per_task.values() for k in a):
            sign = 1 if HIGHER_IS_BETTER[score] else -1
            envs = [env for env, a in per_task.items() if score in a]
            seeds = []
            for env in envs:
                models = _compared(compared[env].scores, compared[env].closed_loop, data_set, score)
                seeds.append((sign * np.stack([m.scores[data_set][score] for m in models]),
                              [compared[env].closed_loop[m.model] for m in models]))
            mean, low, high = kendall_over_tasks(seeds)
            picks = [per_task[env][score] for env in envs]
            out.setdefault(data_set, {})[score] = {
                "kendall_tau_mean": mean, "kendall_tau_low": low, "kendall_tau_high": high, "tasks": len(envs),
                "picks_the_best": sum(a["picks_the_best"] for a in picks),
                "papers_tasks": sum(a["picks_papers_best"] is not None for a in picks),
                "picks_papers_best": sum(bool(a["picks_papers_best"]) for a in picks)}
    return out


def render(tasks: dict[str, TaskResult], fmt: str) -> str:
    """Each task's tables (`render_task`), then with two tasks or more and a store their agreement across tasks;
    or all of it as JSON."""
    from mbrl_mujoco.trust_test import DATA_SETS, SCORES

    if fmt == "json":
        return json.dumps({"tasks": {env: {
            "timing_s": t.timing,
            "models": [{"model": m.model, "fit_s": m.fit_s, "score_s": m.score_s,
                        "scores": {d: {k: _finite(m.mean(d, k)) for k in SCORES} for d in DATA_SETS},
                        "per_seed": {d: {k: [_finite(float(x)) for x in m.scores[d][k]] for k in SCORES}
                                     for d in DATA_SETS}} for m in t.scores],
            **({"closed_loop": t.closed_loop_means,
                "closed_loop_per_seed": {m: r.tolist() for m, r in t.closed_loop.items()},
                "agreement": {d: agreement(t.scores, t.closed_loop_means, d, env) for d in DATA_SETS}}
               if t.closed_loop else {}),
        } for env, t in tasks.items()}, "across_tasks": across_tasks(tasks)}, indent=2)
    from mbrl_mujoco.viz.tables import task_label

    lines = []
    for env, t in tasks.items():
        lines += [f"## {task_label(env)}", "", render_task(env, t.scores, t.timing, t.closed_loop_means), ""]
    summary = across_tasks(tasks)
    if len(tasks) > 1 and summary:
        lines += [f"## Across {len(tasks)} tasks", "",
                  "_Kendall's τ with the closed-loop ranking, its mean over the tasks [95 % interval, from "
                  "resampling the seeds of the trust test and of the closed loop within each task]; on how many "
                  "tasks the score puts first the closed loop's best; and, where the paper ran the task and these "
                  "models, on how many its pick is the paper's best_", ""]
        scores = list(dict.fromkeys(k for d in summary.values() for k in d))
        lines += markdown_table(["score", *summary], [[LABELS[k], *(_summary(summary[d].get(k)) for d in summary)]
                                                      for k in scores])
    return "\n".join(lines).rstrip() + "\n"


def _summary(a: dict | None) -> str:
    if a is None:
        return "–"
    paper = f"; the paper's best on {a['picks_papers_best']} of {a['papers_tasks']}" if a["papers_tasks"] else ""
    return (f"τ {_tau(a['kendall_tau_mean'])} [{_tau(a['kendall_tau_low'])}, {_tau(a['kendall_tau_high'])}], "
            f"best on {a['picks_the_best']} of {a['tasks']}{paper}")


def _tau(x: float) -> str:
    """Two decimals; a mean of τ that is 0 but for rounding (−1e-17) is 0.00, not −0.00."""
    return f"{x:.2f}".replace("-0.00", "0.00")


def render_task(env: str, scores, timing: dict[str, float], closed_loop: dict[str, float] | None) -> str:
    """One task's tables: per data set each model's scores, then the agreement with the closed loop."""
    from mbrl_mujoco.trust_test import DATA_SETS, SCORES
    from mbrl_mujoco.viz.tables import model_label

    lines = []
    for data_set in DATA_SETS:
        lines += [f"### Data set: {data_set}", ""]
        lines += markdown_table(["model", *(LABELS[k] for k in SCORES), "fit s", "score s"],
                                [[model_label(m.model), *(_number(m.mean(data_set, k)) for k in SCORES),
                                  f"{m.fit_s:.1f}", f"{m.score_s:.1f}"] for m in scores])
        lines.append("")
    if closed_loop:
        best = max(closed_loop, key=closed_loop.get)
        lines += [f"### Against the closed loop (best there: {model_label(best)})", "",
                  "_Kendall's τ between the models' ranking by the score and by their closed-loop mean return, and the "
                  "model the score puts first (✓ where it is the closed loop's best of the models that have the "
                  "score)_", ""]
        by_set = {d: agreement(scores, closed_loop, d, env) for d in DATA_SETS}
        lines += markdown_table(["score", *DATA_SETS],
                                [[LABELS[k], *(_agreement(by_set[d].get(k)) for d in DATA_SETS)]
                                 for k in dict.fromkeys(k for d in DATA_SETS for k in by_set[d])])
        lines.append("")
    lines.append(f"trust: {len(scores)} models in {timing['total']:.0f} s (reference run {timing['reference']:.0f} s, "
                 f"held-out run {timing['held_out']:.0f} s, fitting and scoring {timing['total'] - timing['reference'] - timing['held_out']:.0f} s)")
    return "\n".join(lines)


def _agreement(a: dict | None) -> str:
    from mbrl_mujoco.viz.tables import model_label

    if a is None:
        return "–"
    return f"τ {a['kendall_tau']:.2f}, {model_label(a['picks'])} {'✓' if a['picks_the_best'] else '✗'}"


def _number(x: float) -> str:
    return "–" if math.isnan(x) else f"{x:.3g}"


def _finite(x: float) -> float | None:
    return None if math.isnan(x) else x
