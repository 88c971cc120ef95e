"""`mbrl-mujoco reproduce`: rerun a store's finished cells at this revision and say, per run, whether its numbers hold."""

from __future__ import annotations

import argparse
import json
import math
import sys

from mbrl_mujoco.commands import DEFAULT_RESULTS, markdown_table, positive_int, seed_list

HELP = ("rerun stored cells with this code and compare: identical (required on the platform that made them), "
        "consistent (a two-sample test on the per-seed means, required elsewhere) or inconsistent")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--results", default=DEFAULT_RESULTS, help=f"the store to check (default: {DEFAULT_RESULTS}); "
                        "it is only read")
    parser.add_argument("--envs", default=None, metavar="LIST", help="only runs of these tasks (comma-separated)")
    parser.add_argument("--models", default=None, metavar="LIST", help="only runs of these models (comma-separated)")
    parser.add_argument("--runs", type=seed_list, default=None, metavar="IDS",
                        help="only these runs (ids as `table --format json` and the store give them)")
    parser.add_argument("--seeds", type=seed_list, default=None, metavar="LIST",
                        help="rerun only these of each run's seeds (default: all of them)")
    parser.add_argument("--episodes", type=positive_int, default=None, metavar="E",
                        help="rerun and compare only the first E episodes (default: all)")
    parser.add_argument("--threads", type=positive_int, default=None,
                        help="torch threads per rerun (default: the stored run's own, 1 where it was not recorded)")
    parser.add_argument("--workers", type=int, default=None,
                        help="reruns at once (default: cores / threads); 0 reruns in this process, for debugging")
    parser.add_argument("--yes", action="store_true", help="start even reruns estimated above one core-hour")
    parser.add_argument("--format", choices=("markdown", "json"), default="markdown", help="output (default: markdown)")


def main(args: argparse.Namespace) -> int:
    from mbrl_mujoco import reproduce
    from mbrl_mujoco.commands.bench import ASK_ABOVE_CORE_HOURS, ESTIMATE_BAND, GridProgress
    from mbrl_mujoco.profiles import cost_estimate
    from mbrl_mujoco.results import ResultsStore, StoreError

    names = lambda text: None if text is None else [n.strip() for n in text.split(",") if n.strip()]  # noqa: E731
    try:
        if args.workers is not None and args.workers < 0:
            raise ValueError(f"--workers must be 0 (rerun in this process) or more, got {args.workers}")
        with ResultsStore(args.results, readonly=True) as store:
            runs = reproduce.select_runs(store, envs=names(args.envs), models=names(args.models), run_ids=args.runs)
            configs = [reproduce.rerun_config(run, seeds=args.seeds, episodes=args.episodes) for run in runs]
            hours = sum(cost_estimate(config) for config in configs) / 3600
            print(f"reproduce: {len(runs)} runs of {args.results}, estimated at {hours:.2f} core-hours "
                  f"({ESTIMATE_BAND})", file=sys.stderr)
            if hours > ASK_ABOVE_CORE_HOURS and not args.yes:
                raise ValueError(f"these reruns are estimated at {hours:.1f} core-hours (more than "
                                 f"{ASK_ABOVE_CORE_HOURS:g}); add --yes, or choose fewer (--envs, --models, --runs, "
                                 "--seeds, --episodes)")
            comparisons = reproduce.rerun(store, runs, seeds=args.seeds, episodes=args.episodes,
                                          workers=args.workers, threads=args.threads, progress_factory=GridProgress)
    except (ValueError, StoreError) as err:
        print(f"mbrl-mujoco reproduce: error: {err}", file=sys.stderr)
        return 2
    except RuntimeError as err:
        print(f"mbrl-mujoco reproduce: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("\ninterrupted: nothing was written", file=sys.stderr)
        return 130
    print(render(comparisons, args.format))
    return 0 if all(c.passed for c in comparisons) else 1


def render(comparisons, fmt: str) -> str:
    """The comparisons as a markdown table with a closing line, or JSON."""
    from mbrl_mujoco.reproduce import ALPHA

    rows = []
    for c in comparisons:
        difference, t, p, (low, high) = c.test()
        rows.append({
            "run": c.stored_run.id, "cell": f"{c.stored_run.env}/{c.stored_run.model}",
            "seeds": list(c.rerun_run.seeds), "episodes": int(c.rerun.shape[1]), "verdict": c.verdict,
            "required": "identical" if c.same_platform else "consistent", "passed": c.passed,
            "difference": difference, "interval": [low, high], "welch_t": t, "p": p,
            "largest_return_difference": float(abs(c.rerun - c.stored).max()),
            "platform_differences": c.platform_differences,
        })
    if fmt == "json":
        return json.dumps([{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()}
                           for row in rows], indent=2)
    number = lambda x: "–" if math.isnan(x) else f"{x:.3g}"  # noqa: E731
    lines = markdown_table(
        ["run", "cell", "seeds", "episodes", "verdict", "required", "Δ mean return [95 % CI]", "Welch t", "p",
         "largest |Δ| of a return", "where it ran differs in"],
        [[str(r["run"]), r["cell"], ",".join(map(str, r["seeds"])), str(r["episodes"]),
          r["verdict"] + ("" if r["passed"] else " ✗"), r["required"],
          f"{r['difference']:+.3g} [{number(r['interval'][0])}, {number(r['interval'][1])}]",
          number(r["welch_t"]), number(r["p"]), f"{r['largest_return_difference']:.3g}",
          "; ".join(r["platform_differences"]) or "nothing"] for r in rows])
    failed = sum(not r["passed"] for r in rows)
    lines.append("")
    lines.append(f"reproduce: {len(rows) - failed} of {len(rows)} runs hold (identical where the platform is the "
                 f"stored one, else consistent: Welch's t-test on the per-seed means, p ≥ {ALPHA})"
                 + (f"; {failed} do not" if failed else ""))
    return "\n".join(lines)
