"""The campaign scripts under results/ (run_faithful.sh, run_walkers.sh and its GPU part, run_ablations.sh,
planners/run.sh) against a fake `mbrl-mujoco` that logs its arguments: each script runs the benches it says, and
`results/campaign.sh` commits a store after a bench that ran a cell, and only then, with the removal of a committed
checkpoint; `results/snapshot.sh` commits a store in flight, and `results/stop.sh` stops its benches, then commits it."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SCRIPTS = ["results/paper/run_faithful.sh", "results/paper/run_walkers.sh", "results/paper/run_walkers_gpu.sh",
           "results/paper/run_ablations.sh", "results/planners/run.sh"]

FAKE_MBRL = """#!/usr/bin/env bash
# A bench that logs its arguments, appends to its store and says it ran a cell when $RAN is 1.
[ "$2" = --help ] && { echo "  --yes"; exit 0; }
printf '%s\\n' "$*" >> "$BENCH_LOG"
store=$(sed -n 's/.*--results \\([^ ]*\\).*/\\1/p' <<< "$*")
mkdir -p "$(dirname "$store")" && echo "episode" >> "$store" && rm -rf "$store.checkpoints"
echo "bench: ${RAN:-1} cells run, 0 finished earlier, 0 failed; results in $store"
"""


def git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", *args], cwd=repo, check=True, capture_output=True, text=True).stdout


@pytest.fixture
def checkout(tmp_path: Path) -> Path:
    """A git repository holding the campaign scripts and a committed store with a committed checkpoint."""
    repo = tmp_path / "repo"
    for script in ["results/campaign.sh", *SCRIPTS]:
        (repo / script).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(REPO / script, repo / script)
    (repo / "results/paper/results.db").write_text("store\n")
    (repo / "results/paper/results.db.checkpoints").mkdir()
    (repo / "results/paper/results.db.checkpoints/cell.pkl").write_text("checkpoint\n")
    (tmp_path / "mbrl").write_text(FAKE_MBRL)
    (tmp_path / "mbrl").chmod(0o755)
    git(repo, "init", "-q")
    git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "add", "-A")
    git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "start")
    return repo


def script_env(home: Path, **extra: str) -> dict[str, str]:
    """The environment a script runs in here: PATH, HOME, a git identity, and `extra`."""
    return {"PATH": os.environ["PATH"], "HOME": str(home), "GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t",
            "GIT_COMMITTER_NAME": "t", "GIT_COMMITTER_EMAIL": "t@t", **extra}


def run_script(repo: Path, script: str, *args: str, ran: int = 1, **extra_env: str) -> list[str]:
    """Run `script` with the fake bench (and `extra_env`); the argument lines of its bench calls."""
    log = repo.parent / "bench.log"
    log.unlink(missing_ok=True)
    env = script_env(repo.parent, MBRL=str(repo.parent / "mbrl"), BENCH_LOG=str(log), RAN=str(ran), **extra_env)
    out = subprocess.run(["bash", script, *args], cwd=repo, env=env, check=True, capture_output=True, text=True)
    (repo.parent / "script.out").write_text(out.stdout)
    return log.read_text().splitlines()


def test_run_faithful_runs_every_cell_a_bench_at_a_time_and_commits_each(checkout: Path):
    calls = run_script(checkout, "results/paper/run_faithful.sh", "pendulum", "reacher")
    cells = [(c.split("--envs ")[1].split()[0], c.split("--models ")[1].split()[0], c.split("--seeds ")[1])
             for c in calls]
    nets = [(env, m, "0,1,2,3,4") for env in ("pendulum", "reacher")
            for m in ("det_nn", "det_ensemble", "anchored_ensemble")]
    per_seed = lambda model: [(env, model, str(s)) for env in ("pendulum", "reacher") for s in range(5)]  # noqa: E731
    oracle = [(env, "oracle", "0,1,2,3,4") for env in ("pendulum", "reacher")]
    assert cells == nets + per_seed("gp") + oracle + per_seed("concrete_dropout")
    assert all("--yes --workers 1 --threads 1 --results results/paper/results.db --profile paper" in c for c in calls)
    messages = git(checkout, "log", "--format=%s").splitlines()
    assert len(messages) == len(calls) + 1  # one commit per bench that ran a cell
    assert messages[0] == "results/paper: reacher/concrete_dropout seeds 4 (faithful)"
    assert git(checkout, "status", "--porcelain") == ""
    # The first commit after the checkpoint's bench removed it takes its removal along.
    first = git(checkout, "log", "--reverse", "--format=%H").splitlines()[1]
    assert "results/paper/results.db.checkpoints/cell.pkl" in git(checkout, "show", "--stat", "--format=", first)


def test_run_walkers_runs_the_walkers_on_pybullet_the_oracle_before_the_ensembles_and_no_concrete_dropout(
        checkout: Path):
    calls = run_script(checkout, "results/paper/run_walkers.sh")
    cells = [(c.split("--envs ")[1].split()[0], c.split("--models ")[1].split()[0], c.split("--seeds ")[1])
             for c in calls]
    walkers = ("hopper", "half_cheetah")
    per_seed = lambda model: [(env, model, str(s)) for env in walkers for s in range(5)]  # noqa: E731
    together = lambda model: [(env, model, "0,1,2,3,4") for env in walkers]  # noqa: E731
    oracle = [(env, "oracle", f"{s} --episodes 11") for env in walkers for s in range(5)]
    assert cells == (per_seed("det_nn") + per_seed("gp") + oracle + together("det_ensemble")
                     + together("anchored_ensemble") + together("prob_ensemble"))
    assert all("--profile paper --backend pybullet" in c for c in calls)
    assert git(checkout, "log", "--format=%s").splitlines()[0] == (
        "results/paper: half_cheetah/prob_ensemble seeds 0,1,2,3,4 (faithful, pybullet)")
    assert [c for c in run_script(checkout, "results/paper/run_walkers.sh", "half_cheetah") if "hopper" in c] == []


def test_run_walkers_gpu_runs_concrete_dropout_on_cuda_a_task_at_a_time(checkout: Path):
    calls = run_script(checkout, "results/paper/run_walkers_gpu.sh")
    assert calls == [f"bench --yes --workers 1 --threads 1 --results results/paper/results.db --profile paper --backend "
                     f"pybullet --device cuda --envs {env} --models concrete_dropout --seeds 0,1,2,3,4"
                     for env in ("hopper", "half_cheetah")]
    assert git(checkout, "log", "--format=%s").splitlines()[:2] == [
        f"results/paper: {env}/concrete_dropout seeds 0,1,2,3,4 (faithful, pybullet, cuda)"
        for env in ("half_cheetah", "hopper")]


def test_a_bench_that_ran_nothing_commits_nothing(checkout: Path):
    calls = run_script(checkout, "results/paper/run_ablations.sh", ran=0)
    assert len(calls) == 28  # (b) to (h); (a), (a1) and (a2) a seed at a time; (i); (b) for concrete dropout likewise
    assert all("--profile paper --envs pendulum" in c for c in calls)
    assert calls[11].endswith("--models gp --seeds 4 --set model.gp_kernel=per_output --set model.gp_normalize=max_abs")
    assert calls[12].endswith("--models gp --seeds 0 --set model.gp_normalize=max_abs")
    assert calls[21].endswith("--models gp --seeds 4 --set model.gp_kernel=per_output")
    assert calls[22].endswith("--models concrete_dropout --n-seeds 5 --set model.dropout_masks=per_pass")
    assert calls[-1].endswith("--models concrete_dropout --seeds 4 --set model.train.val_split=random")
    assert git(checkout, "log", "--format=%s").splitlines() == ["start"]


def test_the_planners_script_commits_its_two_stores(checkout: Path):
    calls = run_script(checkout, "results/planners/run.sh")
    assert len(calls) == 1 + 2 + 10
    messages = git(checkout, "log", "--format=%s").splitlines()
    assert messages[-2] == "results/quick: the probabilistic ensemble on the six tasks"
    assert messages[0] == "results/planners: paper pendulum oracle, cem"
    assert git(checkout, "status", "--porcelain") == ""


def test_a_stop_file_ends_a_campaign_after_the_bench_in_flight(checkout: Path):
    """`results/STOP`, made while a bench runs, lets that bench finish and be committed, and starts no other."""
    fake = checkout.parent / "mbrl"
    fake.write_text(FAKE_MBRL.replace('printf', 'touch results/STOP; printf', 1))
    calls = run_script(checkout, "results/paper/run_faithful.sh", "pendulum")
    assert len(calls) == 1
    assert git(checkout, "log", "--format=%s").splitlines() == [
        "results/paper: pendulum/det_nn seeds 0,1,2,3,4 (faithful)", "start"]
    (checkout / "results/STOP").unlink()
    fake.write_text(FAKE_MBRL)
    assert len(run_script(checkout, "results/paper/run_faithful.sh", "pendulum")) == 3 + 5 + 1 + 5


def test_a_dry_run_lists_every_bench_s_cells_left_and_commits_nothing(checkout: Path):
    fake = checkout.parent / "mbrl"
    fake.write_text(FAKE_MBRL.replace('echo "bench:', 'echo "  a cell left"; echo "bench:', 1))
    calls = run_script(checkout, "results/paper/run_faithful.sh", "pendulum", DRY_RUN="1")
    assert len(calls) == 3 + 5 + 1 + 5 and all(c.startswith("bench --dry-run --results") for c in calls)
    assert (checkout.parent / "script.out").read_text() == "  a cell left\n" * len(calls)  # no summaries
    assert git(checkout, "log", "--format=%s").splitlines() == ["start"]


def test_a_snapshot_commits_the_store_with_its_wal_and_the_recorded_checkpoints_but_large_ones_leaving_files_alone(
        checkout: Path):
    import sqlite3

    shutil.copy(REPO / "results/snapshot.sh", checkout / "results/snapshot.sh")
    store, folder = checkout / "results/paper/results.db", checkout / "results/paper/results.db.checkpoints"
    store.unlink()
    writer = sqlite3.connect(store)  # a bench's connection, left open: its last commits are in the -wal file alone
    writer.execute("PRAGMA journal_mode=WAL")
    writer.execute("PRAGMA wal_autocheckpoint=0")
    writer.execute("CREATE TABLE checkpoints (name TEXT PRIMARY KEY, episodes INTEGER NOT NULL)")
    writer.executemany("INSERT INTO checkpoints VALUES (?, ?)", [("run", 4), ("finished", 99), ("large", 2)])
    writer.commit()
    for episodes in (3, 4):  # the one before the recorded one is kept on disk, and not committed
        (folder / f"run.{episodes}.pt").write_bytes(bytes([episodes]) * 100)
    (folder / "large.2.pt").write_bytes(bytes(1_000_001))  # over SNAPSHOT_MAX_MB=1: left out
    on_disk = {p.name: p.read_bytes() for p in folder.iterdir()}
    assert (checkout / "results/paper/results.db-wal").stat().st_size > 0

    def snapshot() -> str:
        return subprocess.run(["bash", "results/snapshot.sh", "results/paper/results.db", "in flight"], cwd=checkout,
                              env=script_env(checkout.parent, SNAPSHOT_MAX_MB="1"), check=True, capture_output=True,
                              text=True).stdout

    out = snapshot()
    assert "in flight" in out and "results.db.checkpoints/large.2.pt left out (over 1 MB)" in out
    files = git(checkout, "ls-tree", "-r", "--name-only", "HEAD", "results/paper").split()
    assert [f for f in files if "results.db" in f] == ["results/paper/results.db", "results/paper/results.db.checkpoints/run.4.pt"]
    committed = checkout.parent / "committed.db"
    committed.write_bytes(subprocess.run(["git", "show", "HEAD:results/paper/results.db"], cwd=checkout,
                                         check=True, capture_output=True).stdout)
    with sqlite3.connect(committed) as copy:
        assert sorted(copy.execute("SELECT name, episodes FROM checkpoints")) == [("finished", 99), ("large", 2),
                                                                                   ("run", 4)]
    assert subprocess.run(["git", "show", "HEAD:results/paper/results.db.checkpoints/run.4.pt"], cwd=checkout,
                          check=True, capture_output=True).stdout == on_disk["run.4.pt"]
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == on_disk
    assert git(checkout, "diff", "--cached", "--name-only") == ""  # the index agrees with the new commit
    writer.execute("INSERT INTO checkpoints VALUES ('other', 1)")  # the bench goes on writing to the same file
    writer.commit()
    assert writer.execute("SELECT count(*) FROM checkpoints").fetchone() == (4,)
    writer.close()

    assert snapshot() != "" and len(git(checkout, "log", "--format=%H").split()) == 3
    head = git(checkout, "rev-parse", "HEAD")
    assert snapshot().endswith("snapshot: nothing new\n") and git(checkout, "rev-parse", "HEAD") == head


FAKE_BENCH = """#!/usr/bin/env bash
# A bench that runs until SIGTERM, then takes a moment to close its store, logging each step.
trap 'echo "$$ stopped" >> "$LOG"; sleep 0.3; echo "$$ closed" >> "$LOG"; exit 0' TERM
echo "$$ started" >> "$LOG"
while true; do sleep 0.05; done
"""


def test_stop_ends_this_checkout_s_benches_of_the_store_one_after_the_other_then_commits_it(
        checkout: Path, tmp_path: Path):
    import signal
    import sqlite3
    import time

    for script in ("results/stop.sh", "results/snapshot.sh"):
        shutil.copy(REPO / script, checkout / script)
    # A store no real bench writes, so that a broken filter cannot stop this machine's own benches.
    store = checkout / "results/stopped/results.db"
    (checkout / "results/stopped/results.db.checkpoints").mkdir(parents=True)
    with sqlite3.connect(store) as db:
        db.execute("CREATE TABLE checkpoints (name TEXT PRIMARY KEY, episodes INTEGER NOT NULL)")
        db.execute("INSERT INTO checkpoints VALUES ('cell', 3)")
    (checkout / "results/stopped/results.db.checkpoints/cell.3.pt").write_bytes(b"weights")
    bench, log, elsewhere = tmp_path / "mbrl-mujoco", tmp_path / "benches.log", tmp_path / "elsewhere"
    bench.write_text(FAKE_BENCH)
    elsewhere.mkdir()
    env = script_env(tmp_path, LOG=str(log))
    pids = []

    def start(cwd: Path, results: str) -> str:  # detached, as a campaign's bench is no child of the one stopping it
        subprocess.run(["bash", "-c", f"setsid bash {bench} bench --yes --results {results} --profile paper "
                        "> /dev/null 2>&1 &"], cwd=cwd, env=env, check=True)
        deadline = time.monotonic() + 10
        while len(log.read_text().splitlines() if log.exists() else []) == len(pids):
            assert time.monotonic() < deadline, "a fake bench did not start"
            time.sleep(0.05)
        pids.append(log.read_text().splitlines()[-1].split()[0])
        return pids[-1]

    try:
        ours = [start(checkout, "results/stopped/results.db") for _ in range(2)]
        others = [start(elsewhere, "results/stopped/results.db"), start(checkout, "results/stopped/results.db.old")]
        stop = subprocess.run(["bash", "results/stop.sh", "results/stopped/results.db", "stopped"], cwd=checkout,
                              env=env, check=True, capture_output=True, text=True, timeout=60)
        events = [line for line in log.read_text().splitlines() if not line.endswith(" started")]
        assert events == [f"{ours[0]} stopped", f"{ours[0]} closed", f"{ours[1]} stopped", f"{ours[1]} closed"]
        for pid in others:
            os.kill(int(pid), 0)  # still running
        assert f"stop: bench {ours[1]} stopped" in stop.stdout and stop.stderr == ""
        assert (checkout / "results/STOP").exists()
        assert git(checkout, "log", "-1", "--format=%s").strip() == "stopped"
        assert git(checkout, "ls-tree", "-r", "--name-only", "HEAD", "results/stopped").split() == [
            "results/stopped/results.db", "results/stopped/results.db.checkpoints/cell.3.pt"]
    finally:
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(int(pid), signal.SIGKILL)
