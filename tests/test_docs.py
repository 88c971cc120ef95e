"""The documentation's code runs as written: every fenced block of "Getting started" and "Your own model, task and
planner" is executed (a block preceded by `<!-- not run by tests/test_docs.py: REASON -->` is left out, its reason
stated on the page), and the README's commands are the pages' own."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
DOCS = REPO / "docs"
SKIP = "<!-- not run by tests/test_docs.py:"
FENCE = re.compile(r"^(?P<before>.*?)^```(?P<lang>\w*)\n(?P<code>.*?)^```$", re.DOTALL | re.MULTILINE)


def blocks(text: str) -> list[tuple[str, str, bool]]:
    """The fenced code blocks of a markdown text, in order: (language, code, whether it is marked not to be run)."""
    found, rest = [], text
    while match := FENCE.search(rest):
        before = match["before"].rstrip().splitlines()
        found.append((match["lang"], match["code"], bool(before) and before[-1].startswith(SKIP)))
        rest = rest[match.end():]
    return found


def page_blocks(name: str) -> list[tuple[str, str, bool]]:
    return blocks((DOCS / name).read_text())


def run(args: list[str], cwd: Path, timeout: int) -> str:
    """What `args` prints in `cwd`, with this python's scripts first on PATH and no PYTHONPATH, as a reader's shell
    has them; it must succeed."""
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    done = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"{args[-1]}\nexited {done.returncode}:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done.stdout


def test_blocks_are_found_with_their_marks():
    text = "a\n<!-- not run by tests/test_docs.py: slow -->\n```bash\nslow\n```\n\n```python\nx = 1\n```\n"
    assert blocks(text) == [("bash", "slow\n", True), ("python", "x = 1\n", False)]


def test_getting_started_skips_only_the_two_install_commands():
    skipped = [code for _, code, skip in page_blocks("getting-started.md") if skip]
    assert [line.split(" && ")[1] for line in skipped] == ["pip install .", 'pip install -e ".[test]"']


@pytest.mark.parametrize("index", [i for i, (lang, _, skip) in enumerate(page_blocks("getting-started.md"))
                                   if not skip])
def test_getting_started_block_runs(index, tmp_path):
    lang, code, _ = page_blocks("getting-started.md")[index]
    assert lang == "python", f"getting-started.md's block {index} is {lang!r}: run it here or mark it"
    run([sys.executable, "-c", code], tmp_path, timeout=300)


def test_your_own_model_page_runs_as_written(tmp_path):
    """The page's model saved as mypkg/ridge.py, its entry-point table parsed, then its commands in that folder."""
    page = page_blocks("your-own.md")
    assert not [code for _, code, skip in page if skip], "every block of your-own.md runs"
    python = [code for lang, code, _ in page if lang == "python"]
    assert len(python) == 1, "the page's one python block is the model that its commands run"
    (tmp_path / "mypkg").mkdir()
    (tmp_path / "mypkg" / "__init__.py").write_text("")
    (tmp_path / "mypkg" / "ridge.py").write_text(python[0])
    for lang, code, _ in page:
        if lang == "toml":
            assert tomllib.loads(code)["project"]["entry-points"]["mbrl_mujoco.models"] == {"ridge": "mypkg.ridge:Ridge"}
        elif lang == "bash":
            table = run(["bash", "-euo", "pipefail", "-c", code], tmp_path, timeout=600)
            assert "| Ridge regression |" in table and "| Gaussian Process |" in table, table
        else:
            assert lang == "python", f"your-own.md holds a {lang!r} block that nothing runs"


def test_readme_commands_are_the_pages_own():
    readme = blocks((REPO / "README.md").read_text())
    install, tests = (code for _, code, skip in page_blocks("getting-started.md") if skip)
    assert readme[0][1] == install and readme[1][1] == tests, "README's two commands differ from getting-started.md's"
    own = [code for lang, code, _ in page_blocks("your-own.md") if lang == "bash"]
    assert [code for _, code, _ in readme[2:3]] == own, "README's own-model commands differ from your-own.md's"


def slug(heading: str) -> str:
    """A heading's anchor as GitHub and MkDocs make it: lower case, punctuation dropped, spaces as hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_readme_links_resolve():
    """The front page is read on GitHub, outside the site's strict build: each relative link names a file of the
    repository, and each link to a heading names one of its own."""
    readme = (REPO / "README.md").read_text()
    anchors = {slug(line.lstrip("#")) for line in readme.splitlines() if line.startswith("#")}
    for target in re.findall(r"\]\(([^)]+)\)", readme):
        if target.startswith(("http://", "https://")):
            continue
        path, _, anchor = target.partition("#")
        if path:
            assert (REPO / path).exists(), f"README links to {path}, which does not exist"
        else:
            assert anchor in anchors, f"README links to #{anchor}, which is none of its headings"
