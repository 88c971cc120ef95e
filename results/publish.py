"""Regenerate every published file from the committed stores, and the README's generated blocks from those files.

    python results/publish.py            # from the repository root, no bench running on the stores

The tables come from `mbrl-mujoco table` on each store (the list `PUBLISHED`, which the tests check against the
committed files), the figures from `mbrl-mujoco plot`, and the README's blocks between `<!-- NAME: begin` and
`<!-- NAME: end -->` from rows of the regenerated tables, so that no number in them is typed by hand.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

from mbrl_mujoco.cli import main as cli_main

REPO = Path(__file__).resolve().parent.parent
RESULTS = REPO / "results"

MUJOCO = ["--backend", "mujoco"]
"""results/paper's tables and figures are those of its runs on MuJoCo: the walkers' faithful cells run on the
pybullet backend (README, "The walkers' world, and which engine runs them") and are published apart
(table_pybullet.md) until one table holds all six tasks."""

PUBLISHED = [  # (folder, profile, file, extra table options)
    ("quick", "quick", "table.md", []),
    ("quick", "quick", "table.json", ["--format", "json"]),
    ("paper", "paper", "table.md", MUJOCO),
    ("paper", "paper", "table.json", [*MUJOCO, "--format", "json"]),
    ("paper", "paper", "comparison.md", [*MUJOCO, "--against-paper"]),
    ("paper", "paper", "table_pybullet.md", ["--backend", "pybullet"]),
    ("planners", "quick", "table_quick.md", []),
    ("planners", "paper", "table_paper.md", []),
]
PLOTTED = [("quick", "quick"), ("paper", "paper")]
"""(folder, profile): Figure 1, curves, compute time, aggregate, and where the store holds variants the ablations."""


def plot_args(folder: str, profile: str, out: Path) -> list[str]:
    """`mbrl-mujoco plot` of results/FOLDER into `out`: the profile's own rows (the default --rows faithful) and
    every variant beside its faithful row in the ablations' figures, each figure as PNG for the README and as PDF
    (vector, fonts embedded) for a paper."""
    return ["plot", "--profile", profile, "--results", str(RESULTS / folder / "results.db"), "--out", str(out),
            "--format", "png,pdf", *(MUJOCO if folder == "paper" else [])]


def table(folder: str, profile: str, *extra: str) -> str:
    """What `mbrl-mujoco table --profile PROFILE --results results/FOLDER/results.db EXTRA…` prints."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        status = cli_main(["table", "--profile", profile, "--results", str(RESULTS / folder / "results.db"), *extra])
    if status != 0:
        raise SystemExit(f"table of results/{folder} failed with status {status}")
    return out.getvalue()


TRUST = ["trust", "--envs", "pendulum,inverted_pendulum,inverted_double_pendulum", "--profile", "paper",
         "--models", "det_nn,det_ensemble,concrete_dropout,anchored_ensemble,gp",
         "--results", str(RESULTS / "paper" / "results.db")]
"""The trust test of the paper profile against its closed loop. Fitting it is `TRUST --data DIR --threads 1
--format json > results/paper/trust.json` (about an hour and a half); the published files read that report back
(`trust_report`)."""


def trust_report(fmt: str) -> str:
    """What `mbrl-mujoco trust` (`TRUST`) prints in `fmt` from the scores of results/paper/trust.json."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        status = cli_main([*TRUST, "--scores", str(RESULTS / "paper" / "trust.json"), "--format", fmt])
    if status != 0:
        raise SystemExit(f"trust of results/paper/trust.json failed with status {status}")
    return out.getvalue()


def table_rows(text: str, title: str | None = None) -> list[str]:
    """The rows of every markdown table in `text`, or of the one whose heading starts with `title`."""
    if title is not None:
        text = text.split(f"### {title}")[1].split("\n### ")[0]
    return [line for line in text.splitlines() if line.startswith("| ")]


def replace_block(readme: str, name: str, lines: list[str]) -> str:
    """`readme` with the lines between its `<!-- NAME: begin…-->` and `<!-- NAME: end -->` markers replaced."""
    begin, end = f"<!-- {name}: begin", f"<!-- {name}: end -->"
    start = readme.index(begin)
    start = readme.index("\n", start) + 1  # the begin marker's line stays as it is
    stop = readme.index(end)
    return readme[:start] + "\n".join(lines) + "\n" + readme[stop:]


def readme_blocks(readme: str) -> str:
    """The README with its generated blocks rebuilt from the published files."""
    paper = RESULTS / "paper"
    comparison, paper_table = (paper / "comparison.md").read_text(), (paper / "table.md").read_text()
    readme = replace_block(readme, "paper tables", [
        *table_rows(comparison, "Returns beside the paper's Table 1"), "",
        ("Ranks by mean return (1 = best), ours / the paper's; ours appear once all five models of a variant have "
         "run on a task:"), "",
        *table_rows(comparison, "Ranking of the five models"), "",
        ("Compute time of each cell (wall-clock on one core, its five seeds together, or the sum of its runs where "
         "marked)"), "and its ratio to det_nn on the task (of the same variant where it ran):", "",
        *table_rows(paper_table, "Compute time (profile paper"), "",
    ])
    aggregate = table_rows(paper_table, "Aggregate over tasks")
    readme = replace_block(readme, "paper aggregate", [
        *aggregate[:2], *(row for row in aggregate[2:] if " · " not in row.split(" | ")[0]), "",  # faithful rows
    ])
    readme = replace_block(readme, "paper diagnostics", diagnostics_rows(paper_table))
    across = (paper / "trust.md").read_text().split("\n## Across ")[1]
    readme = replace_block(readme, "paper trust", [*table_rows(across), ""])
    return replace_block(readme, "planners paper", [
        "The paper profile's pendulum (N = 500, H = 20, 50 episodes, 5 seeds), the cells that ran this session:", "",
        *table_rows((RESULTS / "planners" / "table_paper.md").read_text(), "Returns"), "",
    ])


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
    readme = REPO / "README.md"
    readme.write_text(readme_blocks(readme.read_text()))
    print("rebuilt README.md's generated blocks")


if __name__ == "__main__":
    main()
