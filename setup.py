"""The build records the checkout's git revision in the package (`mbrl_mujoco/REVISION`), so that a store written
by a non-editable install (`pip install .`) still names the code that wrote it. Everything else is pyproject.toml."""

import subprocess
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


def revision() -> str:
    """HEAD, with '+dirty' for uncommitted changes to tracked files; '' outside a git checkout."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], capture_output=True, text=True, cwd=Path(__file__).parent).stdout.strip()

    try:
        head = git("rev-parse", "HEAD")
        return head + ("+dirty" if head and git("status", "--porcelain", "--untracked-files=no") else "")
    except OSError:  # no git
        return ""


class BuildWithRevision(build_py):
    def run(self):
        super().run()
        if not self.editable_mode:  # an editable install reads the checkout itself
            Path(self.build_lib, "mbrl_mujoco", "REVISION").write_text(revision() + "\n")


setup(cmdclass={"build_py": BuildWithRevision})
