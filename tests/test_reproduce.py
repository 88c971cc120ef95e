"""`mbrl-mujoco reproduce`: a store's runs rerun at this revision are identical here, and a store whose numbers the
code does not compute, or that another platform made, is judged by the test the README promises."""

from __future__ import annotations

import json
import shutil
import sqlite3
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mbrl_mujoco.cli import main as cli_main
from mbrl_mujoco.reproduce import ALPHA, Comparison
from mbrl_mujoco.results import ResultsStore, _seal

TINY = ["--profile", "quick", "--n-seeds", "3", "--set", "episodes=3", "--set", "planner.n_sequences=20",
        "--set", "planner.horizon=4", "--workers", "0", "--threads", "1", "--device", "cpu"]


pytestmark = pytest.mark.usefixtures("restore_threads")


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    """A real bench of two cells (the NN and the oracle on the pendulum), three seeds of three episodes."""
    path = tmp_path_factory.mktemp("reproduce") / "r.db"
    assert cli_main(["bench", "--envs", "pendulum", "--models", "det_nn,oracle", *TINY, "--results", str(path)]) == 0
    return path


def _reproduce(capsys, path: Path, *extra: str, workers: str = "0") -> tuple[int, list[dict]]:
    code = cli_main(["reproduce", "--results", str(path), "--format", "json", "--workers", workers, *extra])
    out = capsys.readouterr().out
    return code, json.loads(out) if out.strip() else []


def test_a_store_rerun_on_the_platform_that_made_it_is_identical(store, capsys):
    before = store.read_bytes()
    code, rows = _reproduce(capsys, store, workers="2")  # the bench's own process pool
    assert code == 0
    assert [(r["cell"], r["verdict"], r["required"], r["passed"]) for r in rows] == [
        ("pendulum/det_nn", "identical", "identical", True), ("pendulum/oracle", "identical", "identical", True)]
    assert all(r["platform_differences"] == [] and r["largest_return_difference"] == 0 for r in rows)
    assert store.read_bytes() == before  # only read


def test_a_subset_of_seeds_and_episodes_is_the_same_prefix(store, capsys):
    code, [row] = _reproduce(capsys, store, "--models", "det_nn", "--seeds", "1,2", "--episodes", "2")
    assert code == 0 and (row["seeds"], row["episodes"], row["verdict"]) == ([1, 2], 2, "identical")


def _forge(path: Path, out: Path, *, shift: float = 0.0, platform: dict | None = None) -> Path:
    """A copy of `path` whose det_nn returns moved by `shift` (seed s by s·shift/10 more, so the seeds differ), and
    whose runs say they ran on `platform`; resealed, as an earlier revision of the code would have written it."""
    shutil.copy(path, out)
    with sqlite3.connect(out) as conn:
        run_id = conn.execute("SELECT id FROM runs WHERE model = 'det_nn'").fetchone()[0]
        conn.execute("UPDATE episodes SET return = return + ? * (1 + seed / 10.0) WHERE run_id = ?", (shift, run_id))
        _seal(conn, "episodes")
        if platform is not None:
            conn.execute("UPDATE runs SET platform_json = ?", (json.dumps(platform),))
            _seal(conn, "runs")
    return out


def test_numbers_the_code_does_not_compute_fail_on_the_same_platform(store, tmp_path, capsys):
    """A change of 1e-9 in every return is consistent by any test, but not what this code computes here."""
    code, rows = _reproduce(capsys, _forge(store, tmp_path / "moved.db", shift=1e-9), "--models", "det_nn")
    assert code == 1
    assert [(r["verdict"], r["required"], r["passed"]) for r in rows] == [("consistent", "identical", False)]
    assert 0 < rows[0]["largest_return_difference"] < 1e-8


def test_elsewhere_consistent_passes_and_inconsistent_fails(store, tmp_path, capsys):
    with ResultsStore(store, readonly=True) as s:
        here = s.runs()[0].platform
    elsewhere = {**here, "cpu": "AuthenticAMD AMD EPYC (family 25, model 17)", "torch": {**here["torch"], "threads": 1}}
    code, [row] = _reproduce(capsys, _forge(store, tmp_path / "amd.db", shift=1e-6, platform=elsewhere),
                             "--models", "det_nn")
    assert (code, row["verdict"], row["required"], row["passed"]) == (0, "consistent", "consistent", True)
    assert any(d.startswith("cpu: AuthenticAMD") for d in row["platform_differences"])
    code, [row] = _reproduce(capsys, _forge(store, tmp_path / "far.db", shift=5000.0, platform=elsewhere),
                             "--models", "det_nn")
    assert (code, row["verdict"], row["passed"]) == (1, "inconsistent", False) and row["p"] < ALPHA
    assert row["difference"] == pytest.approx(-5000 * 1.1, rel=1e-6)  # seeds 0, 1, 2 moved by 5000, 5500, 6000
    low, high = row["interval"]
    assert low <= row["difference"] <= high < 0


def test_the_markdown_report_names_the_verdict_and_the_rule(store, capsys):
    assert cli_main(["reproduce", "--results", str(store), "--models", "oracle", "--workers", "0"]) == 0
    out = capsys.readouterr().out
    assert "| identical |" in out and "reproduce: 1 of 1 runs hold" in out


def _comparison(stored: np.ndarray, rerun: np.ndarray) -> Comparison:
    from mbrl_mujoco.results import RunRecord

    run = RunRecord(id=1, env="pendulum", model="det_nn", backend="mujoco", profile="quick", config_hash="h",
                    config={}, seeds=list(range(len(stored))), versions={"torch": "2"}, git_rev=None, device="cpu",
                    host="h", pid=1, status="done", error=None, started_at=0.0, finished_at=1.0, time_planning=None,
                    time_training=None, time_simulation=None, time_wall=None, platform={"cpu": "a"})
    return Comparison(run, replace(run, platform={"cpu": "b"}), stored, rerun)


def test_the_verdicts_by_hand():
    rng = np.random.default_rng(0)
    stored = rng.normal(-300, 20, size=(5, 10))
    assert _comparison(stored, stored.copy()).verdict == "identical"
    assert _comparison(stored, stored + rng.normal(0, 1, size=stored.shape)).verdict == "consistent"
    assert _comparison(stored, stored - 200).verdict == "inconsistent"
    assert _comparison(stored[:1], stored[:1] + 1).verdict == "untestable"  # one seed: no test, and no pass
    assert not _comparison(stored[:1], stored[:1] + 1).passed
    flat = np.zeros((3, 4))  # no spread at all: equal means are consistent, other means are not
    assert _comparison(flat, flat + 0.0).verdict == "identical"
    assert _comparison(flat, flat + 1).verdict == "inconsistent"
    # The test is Welch's: its t and p as scipy computes them from the per-seed means.
    from scipy.stats import ttest_ind

    moved = stored + 15
    difference, t, p, _ = _comparison(stored, moved).test()
    expected = ttest_ind(moved.mean(1), stored.mean(1), equal_var=False)
    assert (t, p) == pytest.approx((expected.statistic, expected.pvalue)) and difference == pytest.approx(15)


@pytest.mark.parametrize("extra, message", [
    (["--runs", "99"], "has no finished run with id 99; its finished runs are 1-2"),
    (["--envs", "hopper"], "has no finished run of the tasks and models asked for; it has pendulum/det_nn, pendulum/oracle"),
    (["--seeds", "7"], "ran seeds [0, 1, 2], none of those asked for"),
])
def test_bad_requests_are_clear_errors_and_run_nothing(store, capsys, extra, message):
    assert cli_main(["reproduce", "--results", str(store), *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and "grid:" not in err


def test_a_missing_store_is_a_clear_error(tmp_path, capsys):
    assert cli_main(["reproduce", "--results", str(tmp_path / "none.db")]) == 2
    assert "does not exist" in capsys.readouterr().err and not (tmp_path / "none.db").exists()
