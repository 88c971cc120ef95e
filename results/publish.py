"""Regenerate every published file from the committed stores, and the pages' generated blocks from those files.

    python results/publish.py            # from the repository root, no bench running on the stores

The tables come from `mbrl-mujoco table` on each store (the list `PUBLISHED`, which the tests check against the
committed files), the figures from `mbrl-mujoco plot`, and the blocks between `<!-- NAME: begin` and
`<!-- NAME: end -->` of the README and the documentation's pages (`PAGES`) from rows of the regenerated tables, so
that no number in them is typed by hand.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
from pathlib import Path

from mbrl_mujoco.cli import main as cli_main

REPO = Path(__file__).resolve().parent.parent
RESULTS = REPO / "results"

FAITHFUL = ["--backend", "faithful"]
"""results/paper's tables and figures hold each task's runs on the engine of the environment it rebuilds: the
walkers' on the pybullet backend, in pybullet-gym's world (docs/tasks.md, "The walkers' world, and which engine runs
them"), the other four tasks' on MuJoCo."""

PUBLISHED = [  # (folder, profile, file, extra table options)
    ("quick", "quick", "table.md", []),
    ("quick", "quick", "table.json", ["--format", "json"]),
    ("paper", "paper", "table.md", FAITHFUL),
    ("paper", "paper", "table.json", [*FAITHFUL, "--format", "json"]),
    ("paper", "paper", "comparison.md", [*FAITHFUL, "--against-paper"]),
    ("planners", "quick", "table_quick.md", []),
    ("planners", "paper", "table_paper.md", []),
]
PLOTTED = [("quick", "quick"), ("paper", "paper")]
"""(folder, profile): Figure 1, curves, compute time, aggregate, and where the store holds variants the ablations."""
PAGES = {  # the pages that quote the published tables, and the generated blocks each holds
    "README.md": ("headline", "paper tally"),
    "docs/results-quick.md": ("quick returns", "quick aggregate", "quick improvement"),
    "docs/planners.md": ("planners quick", "planners paper"),
    "docs/results-paper.md": ("paper tally", "paper tables", "paper aggregate", "walker campaign", "gpu estimate"),
    "docs/trust.md": ("paper trust", "paper diagnostics"),
}


def plot_args(folder: str, profile: str, out: Path) -> list[str]:
    """`mbrl-mujoco plot` of results/FOLDER into `out`: the profile's own rows (the default --rows faithful) and
    every variant beside its faithful row in the ablations' figures, each figure as PNG for the README and the site,
    and as PDF (vector, fonts embedded) for a paper."""
    return ["plot", "--profile", profile, "--results", str(RESULTS / folder / "results.db"), "--out", str(out),
            "--format", "png,pdf", *(FAITHFUL if folder == "paper" else [])]


PAPER_SEEDS = 5
"""The paper profile's seeds: a cell with fewer is not done."""
WALKERS = ("hopper", "half_cheetah")
WALKER_ORACLE_EPISODES = 11
"""The walkers' campaign (results/paper/run_walkers.sh): 5 seeds of every model on the pybullet backend, the
oracle's 10 planned episodes a seed (it does not learn), and concrete dropout left to a GPU (benchmarks/gpu.sh)."""


GPU_FP32_TFLOPS = {"V100": 15.7, "A100": 19.5, "L4": 30.3, "H100 SXM": 66.9, "RTX 4090": 82.6, "L40S": 91.6}
"""Each GPU class's peak float32 rate in TFLOP/s, from its vendor's data sheet: the CUDA cores', since PyTorch's
float32 products do not use the tensor cores (TF32) unless told to, and this project does not tell them."""
GPU_SHARE = 0.5
"""The share of that peak the concrete-dropout estimate assumes, until benchmarks/gpu.sh measures a cell."""


def gpu_estimate() -> list[str]:
    """A row per GPU class, a column per walker: the hours of concrete dropout's cell on one such GPU, from its
    dense layers' FLOPs (`profiles.neural_flops`) at `GPU_SHARE` of the class's peak float32 rate."""
    from mbrl_mujoco.profiles import neural_flops, resolve_config
    from mbrl_mujoco.viz.tables import task_label

    flops = [sum(neural_flops(resolve_config(env, "concrete_dropout", profile="paper", backend="pybullet",
                                             seeds=tuple(range(PAPER_SEEDS)), device="cpu"))) for env in WALKERS]
    lines = ["| GPU (peak float32) | " + " | ".join(task_label(env) for env in WALKERS) + " |",
             "| --- |" + " --- |" * len(WALKERS)]
    for gpu, tflops in GPU_FP32_TFLOPS.items():
        hours = [f / (GPU_SHARE * tflops * 1e12) / 3600 for f in flops]
        lines.append(f"| {gpu} ({tflops} TFLOP/s) | " + " | ".join(f"{h:.1f} h" for h in hours) + " |")
    return [*lines, "", "Their FLOPs, planning and training: "
            + ", ".join(f"{task_label(env)} {f / 1e15:.0f} PFLOP" for env, f in zip(WALKERS, flops)) + ".", ""]


def walker_campaign(cells: list[dict]) -> list[str]:
    """A row per model, a column per walker: its seeds done in `cells` (table.json's), or what is left of it,
    in core-hours estimated as `bench --dry-run` does (`profiles.cost_estimate`), and the total left."""
    from mbrl_mujoco.models import MODEL_NAMES
    from mbrl_mujoco.profiles import cost_estimate, resolve_config
    from mbrl_mujoco.viz.tables import row_label, task_label

    done = {(c["task"], c["model"], c["episodes"]): c["seeds"] for c in cells
            if c["engine"] == "pybullet" and c["variant"] == ""}
    lines = ["| Model | " + " | ".join(task_label(env) for env in WALKERS) + " |", "| --- |" + " --- |" * len(WALKERS)]
    left = gpu = 0.0
    for model in MODEL_NAMES:
        row = []
        for env in WALKERS:
            config = resolve_config(env, model, profile="paper", backend="pybullet", seeds=tuple(range(PAPER_SEEDS)),
                                    episodes=WALKER_ORACLE_EPISODES if model == "oracle" else None, device="cpu")
            seeds = done.get((env, model, config.episodes))
            hours = cost_estimate(config) / 3600 * (1 - (seeds or 0) / PAPER_SEEDS)
            if model == "concrete_dropout":
                gpu += hours
                row.append(f"GPU work: {hours:.0f} core-hours on this CPU")
                continue
            left += hours
            row.append(f"to run, {hours:.1f}" if seeds is None else "done" if seeds == PAPER_SEEDS
                       else f"{seeds} of {PAPER_SEEDS} seeds, {hours:.1f} left")
        lines.append(f"| {row_label((model, ''))} | " + " | ".join(row) + " |")
    return [*lines, "", f"Left to run on a CPU: about {left:.0f} core-hours (0.6 to 3 times the true time), besides "
            f"concrete dropout's {gpu:.0f}, which are GPU work.", ""]


def paper_tally(cells: list[dict]) -> list[str]:
    """The sentence that counts the faithful learnt-model means done (every seed of the cell in `cells`, table.json's)
    within 2 combined standard errors of the paper's Table 1, and names each one outside, with its distance in them."""
    from mbrl_mujoco.viz.tables import PAPER_TABLE1, row_label, task_label

    done = [c for c in cells if c["variant"] == "" and c["seeds"] == PAPER_SEEDS
            and c["model"] in PAPER_TABLE1.get(c["task"], {})]
    outside = []
    for cell in done:
        mean, se = PAPER_TABLE1[cell["task"]][cell["model"]]
        distance = (cell["mean"] - mean) / math.hypot(cell["se"], se)
        if abs(distance) > 2:
            outside.append(f"{row_label((cell['model'], ''))} on {task_label(cell['task'])} "
                           f"({abs(distance):.1f} {'above' if distance > 0 else 'below'})")
    named = ", ".join(outside[:-1]) + " and " + outside[-1] if len(outside) > 1 else "".join(outside)
    return [f"{len(done) - len(outside)} of the {len(done)} learnt-model means done (every seed of the cell in) lie "
            "within 2 combined standard errors of the paper's Table 1"
            + (f"; the {len(outside)} outside: {named}." if outside else "."), ""]


def printed(argv: list[str], what: str) -> str:
    """What `mbrl-mujoco ARGV…` prints; SystemExit naming `what` if it fails."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        status = cli_main(argv)
    if status != 0:
        raise SystemExit(f"{what} failed with status {status}")
    return out.getvalue()


def table(folder: str, profile: str, *extra: str) -> str:
    """What `mbrl-mujoco table --profile PROFILE --results results/FOLDER/results.db EXTRA…` prints."""
    return printed(["table", "--profile", profile, "--results", str(RESULTS / folder / "results.db"), *extra],
                   f"table of results/{folder}")


TRUST = ["trust", "--envs", "pendulum,inverted_pendulum,inverted_double_pendulum,reacher", "--profile", "paper",
         "--models", "det_nn,det_ensemble,concrete_dropout,anchored_ensemble,gp",
         "--results", str(RESULTS / "paper" / "results.db")]
"""The trust test of the paper profile against its closed loop. Fitting it is `TRUST --data DIR --threads 1
--format json > results/paper/trust.json` (about an hour and a half); the published files read that report back
(`trust_report`)."""


def trust_report(fmt: str) -> str:
    """What `mbrl-mujoco trust` (`TRUST`) prints in `fmt` from the scores of results/paper/trust.json."""
    return printed([*TRUST, "--scores", str(RESULTS / "paper" / "trust.json"), "--format", fmt],
                   "trust of results/paper/trust.json")


def section(text: str, title: str) -> str:
    """The part of the markdown `text` under the `###` heading that starts with `title`, up to the next."""
    return text.split(f"### {title}")[1].split("\n### ")[0]


def table_rows(text: str, title: str | None = None) -> list[str]:
    """The rows of every markdown table in `text`, or of the one whose heading starts with `title`."""
    if title is not None:
        text = section(text, title)
    return [line for line in text.splitlines() if line.startswith("| ")]


def replace_block(page: str, name: str, lines: list[str]) -> str:
    """`page` with the lines between its `<!-- NAME: begin…-->` and `<!-- NAME: end -->` markers replaced."""
    begin, end = f"<!-- {name}: begin", f"<!-- {name}: end -->"
    if begin not in page or end not in page:
        raise ValueError(f"no generated block {name!r} (its markers {begin}… and {end})")
    start = page.index(begin)
    start = page.index("\n", start) + 1  # the begin marker's line stays as it is
    stop = page.index(end)
    return page[:start] + "\n".join(lines) + "\n" + page[stop:]


def block_names(page: str) -> list[str]:
    """The names of the generated blocks `page` holds, in order."""
    return re.findall(r"<!-- (.+?): begin", page)


def blocks() -> dict[str, list[str]]:
    """Every generated block's lines, by name, from the published files."""
    paper, quick = RESULTS / "paper", RESULTS / "quick"
    comparison, paper_table = (paper / "comparison.md").read_text(), (paper / "table.md").read_text()
    quick_table = (quick / "table.md").read_text()
    aggregate = table_rows(paper_table, "Aggregate over tasks")
    cells = json.loads((paper / "table.json").read_text())["cells"]
    return {
        "headline": [*table_rows(comparison, "Returns beside the paper's Table 1"), ""],
        "quick returns": [caption(quick_table, "Returns"), "", *table_rows(quick_table, "Returns"), ""],
        "quick aggregate": [*table_rows(quick_table, "Aggregate over tasks"), ""],
        "quick improvement": [*table_rows(quick_table, "Probability of improvement"), ""],
        "planners quick": [*table_rows((RESULTS / "planners" / "table_quick.md").read_text(), "Returns"), ""],
        "planners paper": [
            "The paper profile's pendulum (N = 500, H = 20, 50 episodes, 5 seeds), the cells that ran this session:",
            "", *table_rows((RESULTS / "planners" / "table_paper.md").read_text(), "Returns"), ""],
        "paper tables": [
            *table_rows(comparison, "Returns beside the paper's Table 1"), "",
            ("Ranks by mean return (1 = best), ours / the paper's; on a task where only some of the five have run "
             "(the walkers,"), ("where concrete dropout is GPU work), among those, the paper's re-counted among the "
             "same (of N):"), "",
            *table_rows(comparison, "Ranking of the five models"), "",
            ("Compute time of each cell (wall-clock on one core, its five seeds together, or the sum of its runs "
             "where marked)"), "and its ratio to det_nn on the task (of the same variant where it ran):", "",
            *table_rows(paper_table, "Compute time (profile paper"), ""],
        "paper aggregate": [  # the faithful rows
            *aggregate[:2], *(row for row in aggregate[2:] if " · " not in row.split(" | ")[0]), ""],
        "paper diagnostics": diagnostics_rows(paper_table),
        "paper tally": paper_tally(cells),
        "walker campaign": walker_campaign(cells),
        "gpu estimate": gpu_estimate(),
        "paper trust": [*table_rows((paper / "trust.md").read_text().split("\n## Across ")[1]), ""],
    }


def rebuilt(page: str, generated: dict[str, list[str]] | None = None) -> str:
    """`page` with every generated block it holds rebuilt from the published files."""
    generated = blocks() if generated is None else generated
    for name in block_names(page):
        if name not in generated:
            raise ValueError(f"unknown generated block {name!r}; the blocks are {', '.join(generated)}")
        page = replace_block(page, name, generated[name])
    return page


def caption(text: str, title: str) -> str:
    """The italic caption line under the markdown table whose heading starts with `title`."""
    return next(line for line in section(text, title).splitlines() if line.startswith("_"))


def diagnostics_rows(table_md: str) -> list[str]:
    """One table of the 'all models' row of each 'Diagnostics against return' table, the row named by its
    diagnostic."""
    lines = []
    for part in table_md.split("\n### ")[1:]:
        title = part.splitlines()[0]
        if title.startswith("Diagnostics against return: "):
            header, rule, everyone, *_ = table_rows("### " + part)
            lines = lines or [header.replace("| Model |", "| Diagnostic (its score) |", 1), rule]
            lines.append(everyone.replace("| all models |", f"| {title.split(': ')[1].split(' (profile')[0]} |", 1))
    return [*lines, ""]


def main() -> None:
    for folder, profile, name, extra in PUBLISHED:
        (RESULTS / folder / name).write_text(table(folder, profile, *extra))
        print(f"wrote results/{folder}/{name}")
    for name, fmt in (("trust.json", "json"), ("trust.md", "markdown")):
        (RESULTS / "paper" / name).write_text(trust_report(fmt))
        print(f"wrote results/paper/{name}")
    for folder, profile in PLOTTED:
        if cli_main(plot_args(folder, profile, RESULTS / folder)) != 0:
            raise SystemExit(f"plot of results/{folder} failed")
    generated = blocks()
    for name, names in PAGES.items():
        page = REPO / name
        page.write_text(rebuilt(page.read_text(), generated))
        print(f"rebuilt {name}'s generated blocks: {', '.join(names)}")


if __name__ == "__main__":
    main()
