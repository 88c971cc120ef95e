"""Rerun recordings: a real (tiny) run recorded and read back with rerun's own reader, values checked against
what the loop computed; episode selection, the epistemic band, failures mid-run, bad paths; every task's geoms
and its observation → qpos map."""

from __future__ import annotations

import dataclasses
from collections import defaultdict

import mujoco
import numpy as np
import pytest
from rerun.chunk import RrdReader

from mbrl_mujoco.events import BaseObserver, EpisodeEvent, StepEvent
from mbrl_mujoco.tasks import all_variants, get_task
from mbrl_mujoco.viz.geometry import geom_archetypes, task_view, visible_geoms
from mbrl_mujoco.viz.recording import EpisodeSelection, RerunRecorder, check_record_path

SEEDS = (3, 8)
RECORDED = 8  # the second seed, so a wrong seed index shows
HORIZON = 5
CANDIDATES = 2


class Capture(BaseObserver):
    """Keeps every event the loop reports, to compare the recording with."""

    wants_steps = True

    def __init__(self):
        self.config, self.steps, self.episodes = None, [], []

    def on_run_start(self, config, seeds):
        self.config, self.seeds = config, list(seeds)

    def on_step(self, event: StepEvent) -> None:
        self.steps.append(event)

    def on_episode(self, event: EpisodeEvent) -> None:
        self.episodes.append(event)


def read_rrd(path) -> tuple[dict[str, list[dict]], dict[str, dict]]:
    """(temporal rows per entity, sorted by global_step; static components per entity), via rerun's RrdReader."""
    temporal, static = defaultdict(list), defaultdict(dict)
    for chunk in RrdReader(path).stream():
        rows = chunk.to_record_batch().to_pylist()
        for row in rows:
            row.pop("rerun.controls.RowId", None)
            if chunk.is_static:
                static[chunk.entity_path].update(row)
            else:
                temporal[chunk.entity_path].append(row)
    for rows in temporal.values():
        rows.sort(key=lambda r: r.get("global_step", -1))
    return dict(temporal), dict(static)


@pytest.fixture(scope="module")
def task():
    return get_task("pendulum")


@pytest.fixture(scope="module")
def run(tmp_path_factory, task):
    """A real two-episode pendulum run with the oracle (the first episode random, the second planned), recorded."""
    from mbrl_mujoco.profiles import resolve_config
    from mbrl_mujoco.loop import run_cell

    config = resolve_config(
        "pendulum",
        "oracle",
        profile="quick",
        seeds=SEEDS,
        episodes=2,
        overrides={"planner.n_sequences": "16", "planner.horizon": str(HORIZON), "planner.n_runners_up": "3"},
    )
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    capture = Capture()
    recorder = RerunRecorder(path, task, episodes="all", seed=RECORDED, candidates=CANDIDATES)
    run_cell(config, [capture, recorder])
    return capture, path, read_rrd(path)


def replay(capture: Capture, recorder: RerunRecorder, steps=None, error=None) -> None:
    """Feed captured events to another recorder, as the loop would."""
    recorder.on_run_start(capture.config, capture.seeds)
    episodes = {e.episode: e for e in capture.episodes}
    steps = capture.steps if steps is None else steps
    for i, event in enumerate(steps):
        recorder.on_step(event)
        last = i + 1 == len(steps)
        ends = (last and error is None) or (not last and steps[i + 1].episode != event.episode)
        if ends:  # after a failure the episode in flight never ends
            recorder.on_episode(episodes[event.episode])
    recorder.on_run_end(error)


def _values(rows, column):
    return np.array([r[column] for r in rows], dtype=np.float64)


# ---------------------------------------------------------------------------------------------------------------


def test_entities_and_step_counts(run, task):
    capture, path, (temporal, static) = run
    n_steps = len(capture.steps)
    planned = [e for e in capture.steps if e.plan is not None]
    assert n_steps == 2 * task.horizon and len(planned) == task.horizon
    for name in task.obs_names:
        rows = temporal[f"/obs/{name}/executed"]
        assert len(rows) == n_steps
        assert [r["global_step"] for r in rows] == list(range(n_steps))
        assert [r["step"] for r in rows] == [e.step for e in capture.steps]
        assert [r["episode"] for r in rows] == [e.episode for e in capture.steps]  # the store's index, from 0
        assert len(temporal[f"/obs/{name}/planned"]) == len(planned) - 1  # the last step's prediction has no row
        for part in ("chosen", "executed", "candidates"):
            assert len(temporal[f"/plan/{name}/{part}"]) == len(planned)
        assert f"/obs/{name}/band" not in temporal  # the oracle has no epistemic variance
    for entity in ("/reward", "/explored", "/action/torque", "/world/bodies/pole", "/world/executed"):
        assert len(temporal[entity]) == n_steps, entity
    for entity in ("/world/plan", "/world/candidates", "/planned_return/chosen", "/planned_return/candidates"):
        assert len(temporal[entity]) == len(planned), entity
    assert len(temporal["/world/trail"]) == 2  # one per episode
    # The static shapes: the pole is a capsule, the floor plane a thin box.
    assert "Capsules3D:lengths" in static["/world/bodies/pole/pole"]
    assert "Boxes3D:half_sizes" in static["/world/bodies/world/floor"]
    assert RrdReader(path).blueprints(), "the recording carries its blueprint"
    # Static data shadows temporal data of the same component in the viewer: static rows may only carry styles.
    for entity in static.keys() & temporal.keys():
        shadowed = static[entity].keys() & {c for row in temporal[entity] for c in row if ":" in c}
        assert not shadowed, f"{entity}: static {shadowed} would hide the per-step values"


def test_executed_and_planned_values_equal_the_loops(run, task):
    capture, _, (temporal, _) = run
    s = capture.seeds.index(RECORDED)
    steps = capture.steps
    o = task.obs
    for d, name in enumerate(task.obs_names):
        np.testing.assert_array_equal(
            _values(temporal[f"/obs/{name}/executed"], "Scalars:scalars")[:, 0], [e.obs[s, d] for e in steps]
        )
    np.testing.assert_array_equal(_values(temporal["/reward"], "Scalars:scalars")[:, 0], [e.reward[s] for e in steps])
    np.testing.assert_array_equal(_values(temporal["/action/torque"], "Scalars:scalars")[:, 0], [e.action[s, 0] for e in steps])

    planned = [(g, e) for g, e in enumerate(steps) if e.plan is not None]
    rows = {r["global_step"]: r for r in temporal["/obs/theta_dot/planned"]}
    for g, e in planned[:-1]:  # the one-step-ahead prediction sits at the step it predicts
        assert rows[g + 1]["Scalars:scalars"][0] == e.plan.predicted[s, 0, o.theta_dot]
    returns = {r["global_step"]: r["Scalars:scalars"] for r in temporal["/planned_return/chosen"]}
    candidate_returns = {r["global_step"]: r["Scalars:scalars"] for r in temporal["/planned_return/candidates"]}
    chosen = {r["global_step"]: np.array(r["LineStrips2D:strips"][0]) for r in temporal["/plan/sin_theta/chosen"]}
    candidate_lines = {r["global_step"]: np.array(r["LineStrips2D:strips"]) for r in temporal["/plan/sin_theta/candidates"]}
    executed = {r["global_step"]: np.array(r["LineStrips2D:strips"][0]) for r in temporal["/plan/sin_theta/executed"]}
    for g, e in planned:
        assert returns[g] == [e.plan.planned_return[s]]
        np.testing.assert_array_equal(candidate_returns[g], e.plan.candidate_returns[s, :CANDIDATES])
        # 2D line: the observation the plan started from, then the H predictions (stored as float32 by rerun)
        np.testing.assert_allclose(chosen[g][:, 1], [e.obs[s, o.sin_theta], *e.plan.predicted[s, :, o.sin_theta]], rtol=1e-6)
        assert candidate_lines[g].shape == (CANDIDATES, HORIZON + 1, 2)
        np.testing.assert_allclose(candidate_lines[g][:, 1:, 1], e.plan.candidate_predicted[s, :CANDIDATES, :, o.sin_theta], rtol=1e-6)
        followed = [e.obs[s, o.sin_theta]] + [x.next_obs[s, o.sin_theta] for x in steps[g : g + HORIZON] if x.episode == e.episode]
        np.testing.assert_allclose(executed[g][:, 1], followed, rtol=1e-6)
        assert np.all(np.diff(chosen[g][:, 0]) > 0), "x is the lead time"


def _tip(cos, sin):
    """The pendulum's tip from its angle: a rod of length 1 from the origin, upright at θ = 0, leaning toward +x."""
    norm = np.hypot(cos, sin)
    return np.stack([sin / norm, np.zeros_like(cos), cos / norm], axis=-1)


def _rotate(q_xyzw, v):
    x, y, z, w = q_xyzw
    u = np.array([x, y, z])
    return v + 2 * np.cross(u, np.cross(u, v) + w * v)


def test_3d_poses_and_paths_follow_the_pendulums_angle(run, task):
    capture, _, (temporal, _) = run
    s = capture.seeds.index(RECORDED)
    o = task.obs
    steps = capture.steps
    poses = temporal["/world/bodies/pole"]
    for e, pose in zip(steps, poses):  # the robot is drawn after the step
        tip = _tip(e.next_obs[s, o.cos_theta], e.next_obs[s, o.sin_theta])
        np.testing.assert_allclose(_rotate(pose["Transform3D:quaternion"][0], np.array([0, 0, 1.0])), tip, atol=1e-6)
    executed = temporal["/world/executed"]
    for e, row in zip(steps, executed):
        np.testing.assert_allclose(row["LineStrips3D:strips"][0][0], _tip(e.next_obs[s, o.cos_theta], e.next_obs[s, o.sin_theta]), atol=1e-6)
    plans = {r["global_step"]: np.array(r["LineStrips3D:strips"][0]) for r in temporal["/world/plan"]}
    for g, e in enumerate(steps):
        if e.plan is not None:
            predicted = e.plan.predicted[s]
            np.testing.assert_allclose(plans[g], _tip(predicted[:, o.cos_theta], predicted[:, o.sin_theta]), atol=1e-6)
    candidate_lines = {r["global_step"]: np.array(r["LineStrips3D:strips"]) for r in temporal["/world/candidates"]}
    assert all(r.shape == (CANDIDATES, HORIZON, 3) for r in candidate_lines.values())


def test_default_records_only_the_last_episode_and_recordings_do_not_mix(run, task, tmp_path):
    capture, first_path, _ = run
    other = RerunRecorder(tmp_path / "last.rrd", task)  # default: the last episode, the first seed
    replay(capture, other)
    temporal, _ = read_rrd(tmp_path / "last.rrd")
    rows = temporal["/obs/theta_dot/executed"]
    assert {r["episode"] for r in rows} == {1} and len(rows) == task.horizon
    np.testing.assert_array_equal(_values(rows, "Scalars:scalars")[:, 0], [e.obs[0, 2] for e in capture.steps[task.horizon :]])
    assert len(read_rrd(first_path)[0]["/obs/theta_dot/executed"]) == 2 * task.horizon  # untouched
    assert other.recorded_episodes == [1]


def test_episode_list_records_those_episodes_only(run, task, tmp_path):
    capture, _, _ = run
    recorder = RerunRecorder(tmp_path / "first.rrd", task, episodes="0")
    replay(capture, recorder)
    temporal, _ = read_rrd(tmp_path / "first.rrd")
    assert {r["episode"] for r in temporal["/reward"]} == {0}
    assert "/world/plan" not in temporal  # the first episode is random: nothing was planned


def test_epistemic_band_is_two_sigma_around_the_one_step_prediction(run, task, tmp_path):
    capture, _, _ = run
    rng = np.random.default_rng(0)
    steps = []
    for e in capture.steps:
        if e.plan is not None:
            variance = rng.uniform(0.0, 0.1, size=e.plan.predicted.shape)
            e = dataclasses.replace(e, plan=dataclasses.replace(e.plan, epistemic=variance))
        steps.append(e)
    recorder = RerunRecorder(tmp_path / "band.rrd", task, episodes="1", seed=RECORDED)
    replay(capture, recorder, steps=steps)
    temporal, _ = read_rrd(tmp_path / "band.rrd")
    s = capture.seeds.index(RECORDED)
    band = {r["global_step"]: r["Scalars:scalars"] for r in temporal["/obs/theta_dot/band"]}
    lines = {r["global_step"]: np.array(r["LineStrips2D:strips"]) for r in temporal["/plan/theta_dot/band"]}
    for g, e in enumerate(steps):
        if e.plan is None:
            continue
        mean, sigma = e.plan.predicted[s, :, 2], 2 * np.sqrt(e.plan.epistemic[s, :, 2])
        if g + 1 in band:
            np.testing.assert_allclose(band[g + 1], [mean[0] - sigma[0], mean[0] + sigma[0]])
        np.testing.assert_allclose(lines[g][:, 1:, 1], [mean - sigma, mean + sigma], rtol=1e-5, atol=1e-6)
    assert len(band) == task.horizon - 1


def test_a_failed_run_still_writes_the_episode_in_flight(run, task, tmp_path):
    capture, _, _ = run
    half = capture.steps[: task.horizon + 7]
    recorder = RerunRecorder(tmp_path / "crash.rrd", task)
    replay(capture, recorder, steps=half, error=RuntimeError("model diverged"))
    temporal, _ = read_rrd(tmp_path / "crash.rrd")
    assert [r["step"] for r in temporal["/reward"]] == list(range(7))


# ---------------------------------------------------------------------------------------------------------------
# Bad input fails before any work


def test_bad_record_paths_are_refused_with_the_reason(tmp_path, task):
    with pytest.raises(ValueError, match=r"ending in \.rrd"):
        check_record_path(tmp_path / "run.txt")
    with pytest.raises(ValueError, match="does not exist"):
        check_record_path(tmp_path / "missing" / "run.rrd")
    with pytest.raises(ValueError, match="is a folder"):
        (tmp_path / "dir.rrd").mkdir()
        check_record_path(tmp_path / "dir.rrd")
    with pytest.raises(ValueError, match="cannot be written"):
        check_record_path("/proc/run.rrd")  # not writable even for root
    with pytest.raises(ValueError, match=r"ending in \.rrd"):
        RerunRecorder(tmp_path / "run", task)
    assert not list(tmp_path.glob("run*")), "nothing was written"
    assert check_record_path(tmp_path / "ok.rrd") == tmp_path / "ok.rrd"


def test_episode_selection_and_seed_are_validated(tmp_path, task):
    assert EpisodeSelection.parse("last").mode == "last"
    assert EpisodeSelection.parse(" ALL ").mode == "all"
    assert EpisodeSelection.parse("1,5,10").episodes == {1, 5, 10}
    assert EpisodeSelection.parse("0").episodes == {0}  # the random episode, as the store counts
    for bad in ("first", "1,x", "", "-1"):
        with pytest.raises(ValueError, match="record-episodes"):
            EpisodeSelection.parse(bad)
    recorder = RerunRecorder(tmp_path / "seed.rrd", task, seed=4)
    with pytest.raises(ValueError, match=r"--record-seed 4 is not one of the run's seeds \[0, 1\]"):
        recorder.on_run_start({}, [0, 1])


# ---------------------------------------------------------------------------------------------------------------
# Every task: its geoms draw, and its observation maps back to a configuration with the same task point




@pytest.mark.parametrize("name, variant", all_variants())
def test_every_geom_draws_and_observations_map_back_to_the_task_point(name, variant):
    task = get_task(name, variant)
    model = task.model
    assert len(geom_archetypes(model)) == len(visible_geoms(model)) > 0
    kinematics, qpos_from_obs = task_view(task)
    rng = np.random.default_rng(1)
    data = mujoco.MjData(model)
    qpos0, qvel0 = task.reset_state(rng)
    data.qpos[:], data.qvel[:] = qpos0, qvel0
    mujoco.mj_forward(model, data)
    states, observations = [], []
    for _ in range(12):  # a short random trajectory, with a moving root where there is one
        data.ctrl[:] = rng.uniform(task.act_low, task.act_high)
        mujoco.mj_step(model, data, nstep=task.frame_skip)
        if task.post_step is not None:
            task.post_step(data.qpos, data.qvel, task.dt)
        state = np.empty(kinematics.nstate)
        mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        states.append(state)
        observations.append(task.observation(data.qpos.copy(), data.qvel.copy(), data.sensordata.copy()))
    _, _, qpos, points = kinematics.from_states(np.stack(states))
    observations = np.stack(observations)
    # One step: the observation and the executed configuration give the same point.
    mapped = qpos_from_obs(observations[:, None], qpos, task.dt)[:, 0]
    np.testing.assert_allclose(kinematics.points_from_qpos(mapped), points, atol=1e-9)
    # A whole trajectory from its first configuration: exact but for the root x, which integrates the observed ẋ
    # (not where the observation clips it: the paper hopper's root, at its foot, passes 10 m/s under random actions).
    clipped = "vx" in task.obs_names and np.any(np.abs(observations[:, task.obs.vx]) == 10.0)
    along = kinematics.points_from_qpos(qpos_from_obs(observations, qpos[0], task.dt))
    if not clipped:
        np.testing.assert_allclose(along, points, atol=0.05 * (1 + np.ptp(points[:, 0])))


# ---------------------------------------------------------------------------------------------------------------
# The command line: `mbrl-mujoco run --record PATH.rrd`

QUICK = ["run", "--env", "pendulum", "--model", "oracle", "--profile", "quick", "--seeds", "0,1", "--episodes", "2",
         "--set", "planner.n_sequences=16", "--set", f"planner.horizon={HORIZON}", "--no-progress"]


def _cli_error(argv, capsys) -> str:
    from mbrl_mujoco.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--record", "{tmp}/run.txt"], r"ending in \.rrd"),
        (["--record", "{tmp}/missing/run.rrd"], "does not exist"),
        (["--record", "/proc/run.rrd"], "cannot be written"),
        (["--record", "{tmp}/run.rrd", "--record-episodes", "first"], "'last', 'all' or comma-separated"),
        (["--record", "{tmp}/run.rrd", "--record-episodes", "1,2"], r"2 episodes \(0–1\), so there is no episode 2"),
        (["--record", "{tmp}/run.rrd", "--record-seed", "7"], r"--record-seed 7 is not one of the run's seeds \[0, 1\]"),
        (["--record-seed", "1"], "--record-seed needs --record"),
    ],
)
def test_cli_refuses_bad_record_options_before_the_run(tmp_path, capsys, extra, message):
    import re

    argv = QUICK + ["--results", str(tmp_path / "results.db")] + [a.format(tmp=tmp_path) for a in extra]
    assert re.search(message, _cli_error(argv, capsys))
    assert not list(tmp_path.glob("*.rrd")), "no recording was started"
    assert not (tmp_path / "results.db").exists(), "no results store was created"


@pytest.mark.parametrize("kind", ["store", "link to a store", "text file"])
def test_record_never_overwrites_what_is_not_a_recording(tmp_path, capsys, kind):
    """`--record PATH.rrd` where PATH.rrd holds a results store, links to one, or is any other file: refused before
    any work, the file left as it was."""
    from mbrl_mujoco.results import ResultsStore

    store = tmp_path / "results.db"
    ResultsStore(store).close()
    target = tmp_path / "precious.rrd"
    if kind == "store":
        target.write_bytes(store.read_bytes())
    elif kind == "link to a store":
        target.symlink_to(store)
    else:
        target.write_text("notes\n")
    before = target.read_bytes()
    argv = QUICK + ["--no-store", "--record", str(target)]
    assert "exists and is not a rerun recording" in _cli_error(argv, capsys)
    assert target.read_bytes() == before


def test_record_may_replace_a_recording_but_never_the_results_store(tmp_path, capsys):
    from mbrl_mujoco.cli import main

    old = tmp_path / "old.rrd"
    assert main(QUICK + ["--no-store", "--record", str(old), "--episodes", "1"]) == 0
    assert main(QUICK + ["--no-store", "--record", str(old)]) == 0  # a recording: replaced, as asked
    same = tmp_path / "same.rrd"
    assert "is the results store (--results)" in _cli_error(QUICK + ["--results", str(same), "--record", str(same)], capsys)
    assert not same.exists()


def test_cli_records_the_chosen_seeds_last_episode(tmp_path, task):
    from mbrl_mujoco.cli import main

    path = tmp_path / "cli.rrd"
    assert main(QUICK + ["--no-store", "--record", str(path), "--record-seed", "1"]) == 0
    temporal, static = read_rrd(path)
    rows = temporal["/obs/cos_theta/executed"]
    assert len(rows) == task.horizon and {r["episode"] for r in rows} == {1}  # the second: 0 is random
    assert len(temporal["/world/plan"]) == task.horizon
    assert "seed 1" in static["/about"]["TextDocument:text"][0]
