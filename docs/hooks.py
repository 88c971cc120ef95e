"""MkDocs hook: the published results, and the repository files the pages link to, served at their own paths.

A page links `results/paper/table.md` or shows `results/quick/figure1.png` as the README did; these files live
outside `docs/`, so they are added to the site here, read from where they are, never copied into the tree."""

from __future__ import annotations

from pathlib import Path

from mkdocs.structure.files import File, InclusionLevel

REPO = Path(__file__).resolve().parent.parent
SERVED = [
    "results/**/*.md", "results/**/*.png", "results/**/*.pdf",
    "viz/README.md", "viz/*.png",
    "examples/mbrl_ridge/README.md", "examples/mbrl_ridge/mbrl_ridge/*.py", "examples/mbrl_ridge/mbrl_ridge/*.xml",
]


def on_files(files, config):
    for pattern in SERVED:
        for path in sorted(REPO.glob(pattern)):
            files.append(File.generated(config, path.relative_to(REPO).as_posix(), abs_src_path=str(path),
                                        inclusion=InclusionLevel.NOT_IN_NAV))
    return files
