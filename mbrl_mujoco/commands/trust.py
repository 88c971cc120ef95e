"""`mbrl-mujoco trust`: rank models on a task in minutes, without the MBRL loop (`mbrl_mujoco.trust_test`)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

from mbrl_mujoco.commands import markdown_table, positive_int, seed_list
from mbrl_mujoco.config import PROFILES

HELP = ("rank models on a task without the MBRL loop: fitted along a fixed reference run, scored on a held-out one "
        "(prediction errors, NLL, calibration, and how the model ranks the planner's candidate sequences)")

LABELS = {"one_step_mse": "one-step MSE", "horizon_mse": "horizon MSE", "nll": "NLL", "coverage_95": "95 % coverage",
          "ranking_rho": "ranking ρ", "regret": "regret"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--env", required=True, help="the task")
    parser.add_argument("--models", default="all", metavar="LIST|all",
                        help="comma-separated learnt models (built-in, plugin or module:Class), or 'all' (default)")
    parser.add_argument("--profile", default="quick", choices=PROFILES, help="paper or quick (default: quick)")
    seeds = parser.add_mutually_exclusive_group()
    seeds.add_argument("--n-seeds", type=positive_int, default=5, help="seeds 0 … N−1, in lockstep (default: 5)")
    seeds.add_argument("--seeds", type=seed_list, default=None, metavar="LIST", help="these seeds instead")
    parser.add_argument("--data", default=None, metavar="DIR",
                        help="keep the reference and held-out runs here and reuse them (default: make them anew)")
    parser.add_argument("--results", default=None, metavar="STORE",
                        help="also compare the ranking with this store's closed-loop returns on the task")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a setting of the reference runs and the models where they read it, e.g. "
                             "--set buffer_size=500")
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
        parse_names(args.env, TASK_NAMES, "task", other=task_class)
        models = parse_names(args.models, LEARNT_MODELS, "model", other=model_class)
        if "oracle" in models:
            raise ValueError("the oracle is the truth the trust test scores against; give learnt models")
        closed_loop = None
        if args.results is not None:
            with ResultsStore(args.results, readonly=True) as store:
                closed_loop = closed_loop_means(store, args.env, args.profile, models)
        overrides = parse_set(args.overrides)
        if args.threads:
            set_threads(args.threads)
        tic = time.perf_counter()
        scores, timing = run_trust_test(args.env, models, profile=args.profile,
                                        seeds=args.seeds or tuple(range(args.n_seeds)), data_dir=args.data,
                                        overrides=overrides)
        timing["total"] = time.perf_counter() - tic
    except (ValueError, StoreError) as err:
        print(f"mbrl-mujoco trust: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return 130
    print(render(scores, timing, closed_loop, args.format))
    return 0


def closed_loop_means(store, env: str, profile: str, models) -> dict[str, float]:
    """Each model's mean return on `env` in `store` (its profile's own configuration), for the models that ran."""
    from mbrl_mujoco.statistics import summarize

    cells = [c for c in summarize(store, profile=profile) if c.env == env and not c.variant and c.model in models]
    if not cells:
        raise ValueError(f"{store.path} has no finished {profile} run of {env} for {', '.join(models)}")
    return {c.model: c.mean for c in cells}


def agreement(scores, closed_loop: dict[str, float], data_set: str = "late") -> dict[str, dict]:
    """Per score, over the models that have it and a closed-loop mean: Kendall's τ-b between their ranking by it
    and by their closed-loop mean return, and whether its best model is their closed-loop best."""
    from mbrl_mujoco.trust import kendall
    from mbrl_mujoco.trust_test import HIGHER_IS_BETTER

    out = {}
    for score, higher in HIGHER_IS_BETTER.items():
        common = [m for m in scores if m.model in closed_loop and not math.isnan(m.mean(data_set, score))]
        if higher is None or len(common) < 2:
            continue
        returns = [closed_loop[m.model] for m in common]
        goodness = [m.mean(data_set, score) * (1 if higher else -1) for m in common]
        best = max(range(len(common)), key=goodness.__getitem__)
        out[score] = {"kendall_tau": float(kendall(goodness, returns)[0]), "models": len(common),
                      "picks": common[best].model, "picks_the_best": returns[best] == max(returns)}
    return out


def render(scores, timing: dict[str, float], closed_loop: dict[str, float] | None, fmt: str) -> str:
    from mbrl_mujoco.trust_test import DATA_SETS, SCORES

    if fmt == "json":
        return json.dumps({
            "timing_s": timing,
            "models": [{"model": m.model, "fit_s": m.fit_s, "score_s": m.score_s,
                        "scores": {d: {k: _finite(m.mean(d, k)) for k in SCORES} for d in DATA_SETS}} for m in scores],
            **({"closed_loop": closed_loop, "agreement": {d: agreement(scores, closed_loop, d) for d in DATA_SETS}}
               if closed_loop else {}),
        }, indent=2)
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
        by_set = {d: agreement(scores, closed_loop, d) for d in DATA_SETS}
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
