"""The committed results are the project's own output: `table` on each committed store gives the committed files,
and the README quotes the generated tables (the quick returns, the comparison with the paper), not numbers typed by hand."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
RESULTS = REPO / "results"
_spec = importlib.util.spec_from_file_location("publish", RESULTS / "publish.py")
publish = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(publish)
PUBLISHED, table, table_rows = publish.PUBLISHED, publish.table, publish.table_rows


@pytest.mark.parametrize("folder, profile, name, extra", PUBLISHED, ids=[f"{f}/{n}" for f, _, n, _ in PUBLISHED])
def test_committed_tables_are_the_table_command_on_the_committed_store(folder, profile, name, extra):
    assert (RESULTS / folder / name).read_text() == table(folder, profile, *extra), (
        f"results/{folder}/{name} is not what `table` gives on the committed store; regenerate it with "
        "`python results/publish.py`")


@pytest.mark.parametrize("name, fmt", [("trust.json", "json"), ("trust.md", "markdown")])
def test_the_committed_trust_test_is_the_trust_command_on_its_report_and_the_store(name, fmt):
    assert (RESULTS / "paper" / name).read_text() == publish.trust_report(fmt), (
        f"results/paper/{name} is not what `trust --scores results/paper/trust.json` gives on the committed store; "
        "regenerate it with `python results/publish.py`")


def test_publish_plots_figure1_as_png_and_pdf_from_the_committed_store(tmp_path, capsys):
    """publish.py's own plot call, on the committed paper store, into a temporary folder (results/ is left as is)."""
    from mbrl_mujoco.cli import main as cli_main

    assert cli_main(publish.plot_args("paper", "paper", tmp_path)) == 0
    for name in ("figure1", "figure1_onecolumn"):
        assert (tmp_path / f"{name}.png").is_file()
        assert (tmp_path / f"{name}.pdf").read_bytes().startswith(b"%PDF")
    assert "figure1 caption:" in capsys.readouterr().out


def test_readme_blocks_are_rebuilt_from_the_published_files():
    readme = (REPO / "README.md").read_text()
    assert publish.readme_blocks(readme) == readme, (
        "README.md's generated blocks are not the published tables' rows; run `python results/publish.py`")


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
