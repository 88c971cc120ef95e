"""The committed results are the project's own output: `table` on each committed store gives the committed files,
and the README and the documentation's pages quote them in generated blocks (the headline comparison with the paper,
the quick returns, the planners, the paper profile's tables), not numbers typed by hand."""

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


@pytest.mark.parametrize("page", publish.PAGES)
def test_pages_quote_the_published_tables_in_generated_blocks(page):
    """Each page holds the generated blocks publish.py writes there, and they are the published tables' rows."""
    text = (REPO / page).read_text()
    assert publish.block_names(text) == list(publish.PAGES[page]), f"{page} does not hold the blocks publish.PAGES names"
    assert publish.rebuilt(text) == text, (
        f"{page}'s generated blocks are not the published tables' rows; run `python results/publish.py`")


def test_every_generated_block_is_on_a_page():
    placed = {name for names in publish.PAGES.values() for name in names}
    assert placed == set(publish.blocks()), "a generated block is on no page, or a page names one that is not made"


def test_the_tally_counts_finished_faithful_cells_and_names_those_outside_2_combined_standard_errors():
    def cell(task, model, mean, se, seeds=5, variant=""):
        return {"task": task, "model": model, "mean": mean, "se": se, "seeds": seeds, "variant": variant}

    paper_nn = -424.68, 25.76  # the pendulum's deterministic NN in the paper's Table 1
    cells = [cell("pendulum", "det_nn", paper_nn[0] - 2.1 * (2 * paper_nn[1] ** 2) ** 0.5, paper_nn[1]),
             cell("reacher", "gp", -31.80, 0.36),
             cell("hopper", "gp", -2000.0, 1.0, seeds=3),  # not done: not counted
             cell("pendulum", "det_nn", 0.0, 1.0, variant="ours"),  # not faithful
             cell("pendulum", "oracle", -246.5, 14.3),  # not in the paper's table
             cell("inverted_pendulum", "det_ensemble", -81.48 + 2.5 * (2 * 18.98 ** 2) ** 0.5, 18.98)]
    assert publish.paper_tally(cells) == [
        "1 of the 3 learnt-model means done (every seed of the cell in) lie within 2 combined standard errors of the "
        "paper's Table 1; the 2 outside: Deterministic NN on Pendulum (2.1 below) and Deterministic Ensemble on "
        "InvertedPendulum (2.5 above).", ""]
    assert publish.paper_tally(cells[1:2])[0].endswith("standard errors of the paper's Table 1.")


def test_the_walker_campaign_counts_the_seeds_of_the_rows_it_runs():
    """The oracle runs its 11 episodes a seed, the others the profile's 100; a row of other episodes, engine or
    variant is not the campaign's."""
    def cell(task, model, seeds, variant="", engine="pybullet", episodes=100):
        return {"task": task, "model": model, "seeds": seeds, "variant": variant, "engine": engine,
                "episodes": episodes}

    cells = [cell("hopper", "det_nn", 5), cell("hopper", "oracle", 3, episodes=11),
             cell("half_cheetah", "oracle", 5),  # the profile's 100 episodes: not the campaign's row
             cell("half_cheetah", "gp", 5, engine="mujoco"), cell("half_cheetah", "gp", 2, variant="ours")]
    rows = {line.split(" | ")[0].lstrip("| "): line.split(" | ")[1:] for line in publish.walker_campaign(cells)[2:9]}
    assert rows["Deterministic NN"][0] == "done" and rows["Gaussian Process"][1].startswith("to run, ")
    hopper, cheetah = rows["Oracle (simulator)"]
    assert hopper.startswith("3 of 5 seeds, ") and hopper.endswith(" left") and cheetah.startswith("to run, ")


def test_an_unknown_or_unclosed_block_is_an_error():
    with pytest.raises(ValueError, match="unknown generated block 'nonesuch'"):
        publish.rebuilt("<!-- nonesuch: begin -->\n<!-- nonesuch: end -->\n")
    with pytest.raises(ValueError, match="no generated block 'headline'"):
        publish.rebuilt("<!-- headline: begin -->\n")
