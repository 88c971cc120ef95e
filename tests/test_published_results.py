"""The committed results are the project's own output: `table` on each committed store gives the committed files,
and the README quotes the generated tables (the quick returns, the comparison with the paper), not numbers typed by hand."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import pytest

from mbrl_mujoco.cli import main as cli_main

REPO = Path(__file__).resolve().parent.parent
RESULTS = REPO / "results"
PUBLISHED = [  # (folder, profile, file, extra table options), as in results/README.md
    ("quick", "quick", "table.md", []),
    ("quick", "quick", "table.json", ["--format", "json"]),
    ("paper", "paper", "table.md", []),
    ("paper", "paper", "table.json", ["--format", "json"]),
    ("paper", "paper", "comparison.md", ["--against-paper"]),
    ("planners", "quick", "table_quick.md", []),
    ("planners", "paper", "table_paper.md", []),
]


def table(folder: str, profile: str, *extra: str) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        assert cli_main(["table", "--profile", profile, "--results", str(RESULTS / folder / "results.db"), *extra]) == 0
    return out.getvalue()


@pytest.mark.parametrize("folder, profile, name, extra", PUBLISHED, ids=[f"{f}/{n}" for f, _, n, _ in PUBLISHED])
def test_committed_tables_are_the_table_command_on_the_committed_store(folder, profile, name, extra):
    assert (RESULTS / folder / name).read_text() == table(folder, profile, *extra), (
        f"results/{folder}/{name} is not what `table` gives on the committed store; regenerate it with the "
        "commands in results/README.md")


def table_rows(text: str, title: str | None = None) -> list[str]:
    """The rows of every markdown table in `text`, or of the one whose heading starts with `title`."""
    if title is not None:
        text = text.split(f"### {title}")[1].split("\n### ")[0]
    return [line for line in text.splitlines() if line.startswith("| ")]


def test_readme_quotes_the_generated_tables():
    readme = (REPO / "README.md").read_text()
    paper = RESULTS / "paper"
    rows = table_rows((paper / "comparison.md").read_text()) + table_rows((paper / "table.md").read_text(), "Compute time")
    quick = (RESULTS / "quick" / "table.md").read_text()
    rows += table_rows(quick, "Returns") + table_rows(quick, "Aggregate over tasks")
    rows += table_rows(quick, "Probability of improvement")
    for profile in ("quick", "paper"):
        rows += table_rows((RESULTS / "planners" / f"table_{profile}.md").read_text(), "Returns")
    missing = [line for line in rows if line not in readme.splitlines()]
    assert not missing, f"README.md lacks these rows of results/paper/comparison.md and the table.md files: {missing}"
