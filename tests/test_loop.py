"""The MBRL loop: replay buffer, prediction diagnostics, events, seed independence, failures."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

import mbrl_mujoco.loop as loop
from mbrl_mujoco.config import ModelConfig, PlannerConfig, config_hash, config_to_dict
from mbrl_mujoco.profiles import resolve_config
from mbrl_mujoco.events import BaseObserver
from mbrl_mujoco.models.base import DynamicsModel, FitReport, ModelDiverged, Prediction
from mbrl_mujoco.loop import ReplayBuffer, prediction_diagnostics, run_cell



def small(env="pendulum", model="det_nn", seeds=(0, 1), episodes=2, **overrides):
    """A small quick-profile cell: few sequences, a short horizon."""
    settings = {"planner.n_sequences": "30", "planner.horizon": "5", **overrides}
    return resolve_config(env, model, profile="quick", seeds=seeds, episodes=episodes, device="cpu", overrides=settings)


class Recorder(BaseObserver):
    def __init__(self, wants_steps=False):
        self.wants_steps = wants_steps
        self.calls, self.steps, self.episodes, self.error = [], [], [], "not called"

    def on_run_start(self, config, seeds):
        self.calls.append("start")
        self.config, self.seeds = config, seeds

    def on_step(self, event):
        self.steps.append(event)

    def on_episode(self, event):
        self.calls.append("episode")
        self.episodes.append(event)

    def on_run_end(self, error):
        self.calls.append("end")
        self.error = error


# ---------------------------------------------------------------------------------------------------------------
# Replay buffer


def test_replay_buffer_keeps_the_last_transitions_in_order():
    buffer = ReplayBuffer(2, 7, 1, 1, device="cpu", dtype=torch.float64)
    reference: list[float] = []
    counter = 0
    for length in (3, 2, 4, 9, 1):
        values = torch.arange(counter, counter + length, dtype=torch.float64)
        counter += length
        obs = torch.stack([values, -values])[..., None]  # seed 1 holds the negatives
        buffer.extend(obs, obs * 10, obs + 0.5)
        reference = (reference + values.tolist())[-7:]
        o, a, n = buffer.transitions()
        assert len(buffer) == len(reference)
        np.testing.assert_array_equal(o[0, :, 0], reference)
        np.testing.assert_array_equal(o[1, :, 0], [-v for v in reference])
        np.testing.assert_array_equal(a[0, :, 0], [10 * v for v in reference])
        inputs, targets = buffer.training_data()
        assert inputs.shape == (2, len(reference), 2)
        np.testing.assert_allclose(targets, 0.5)


# ---------------------------------------------------------------------------------------------------------------
# Prediction diagnostics


class Shift(DynamicsModel):
    """Δs = a + bias, with a constant per-dimension variance (epistemic = aleatoric = var / 2), or none."""

    def __init__(self, n_seeds, dim, bias=0.0, var=None):
        super().__init__(
            in_dim=2 * dim, out_dim=dim, config=ModelConfig(name="shift"),
            generators=[torch.Generator() for _ in range(n_seeds)], dtype=torch.float64,
        )
        self.bias, self.var = bias, var

    def fit(self, inputs, targets):
        return FitReport(np.zeros(self.n_seeds), np.zeros(self.n_seeds), np.zeros(self.n_seeds))

    def predict(self, inputs, *, variance=True):
        mean = inputs[..., self.out_dim :] + self.bias
        if self.var is None:
            return Prediction(mean, None, None)
        half = torch.full_like(mean, self.var / 2)
        return Prediction(mean, half, half.clone())


def test_prediction_diagnostics_against_hand_computation():
    rng = np.random.default_rng(0)
    s, t, d, h = 2, 12, 2, 4
    obs = torch.tensor(rng.normal(size=(s, t, d)))
    actions = torch.tensor(rng.normal(size=(s, t, d)))
    next_obs = obs + actions  # what Shift(bias=0) predicts exactly
    exact = prediction_diagnostics(Shift(s, d), obs, actions, next_obs, h)
    np.testing.assert_allclose(exact["one_step_mse"], 0, atol=1e-24)
    assert np.isnan(exact["nll"]).all() and np.isnan(exact["coverage_95"]).all()
    # the true trajectory is not open-loop consistent (obs are random), so the open-loop error is not 0:
    # reference: from each start roll s ← s + a along the executed actions, compare after h steps
    expected = np.zeros(s)
    for k in range(s):
        errors = []
        for i in range(t - h + 1):
            state = obs[k, i].numpy().copy()
            for j in range(h):
                state = state + actions[k, i + j].numpy()
            errors.append(((state - next_obs[k, i + h - 1].numpy()) ** 2).mean())
        expected[k] = np.mean(errors)
    np.testing.assert_allclose(exact["open_loop_mse"], expected, rtol=1e-12)

    biased = prediction_diagnostics(Shift(s, d, bias=0.1, var=0.04), obs, actions, next_obs, h)
    np.testing.assert_allclose(biased["one_step_mse"], 0.01, rtol=1e-12)
    nll = 0.5 * (np.log(2 * np.pi * 0.04) + 0.01 / 0.04)
    np.testing.assert_allclose(biased["nll"], nll, rtol=1e-12)
    np.testing.assert_allclose(biased["coverage_95"], 1.0)  # |error| 0.1 < 1.96 · 0.2
    narrow = prediction_diagnostics(Shift(s, d, bias=0.1, var=0.0004), obs, actions, next_obs, h)
    np.testing.assert_allclose(narrow["coverage_95"], 0.0)  # |error| 0.1 > 1.96 · 0.02
    # σ = 0.06: the error 0.1 is 1.67 σ, inside the central 95 % and 99 % intervals, outside the 50, 80, 90 % ones
    middle = prediction_diagnostics(Shift(s, d, bias=0.1, var=0.0036), obs, actions, next_obs, h)
    assert [float(middle[f"coverage_{level}"][0]) for level in (50, 80, 90, 95, 99)] == [0, 0, 0, 1, 1]
    short = prediction_diagnostics(Shift(s, d), obs[:, :3], actions[:, :3], next_obs[:, :3], h)
    assert np.isnan(short["open_loop_mse"]).all()


# ---------------------------------------------------------------------------------------------------------------
# The loop


def test_events_returns_and_diagnostics():
    config = small(episodes=3)
    steps, episodes = Recorder(wants_steps=True), Recorder()
    result = run_cell(config, [steps, episodes])
    horizon = 200
    assert episodes.calls == ["start", "episode", "episode", "episode", "end"] and episodes.error is None
    assert episodes.config == config_to_dict(config) and episodes.seeds == [0, 1]
    assert episodes.steps == [] and len(steps.steps) == 3 * horizon
    first, later = steps.steps[0], steps.steps[horizon]
    assert first.plan is None and first.explored.all()
    assert later.plan is not None and later.plan.actions.shape == (2, 5, 1)
    assert later.plan.epistemic is None  # det_nn has none
    for event in steps.steps[horizon:]:  # executed = the plan's first action unless explored
        planned = event.plan.actions[:, 0]
        np.testing.assert_allclose(event.action[~event.explored], planned[~event.explored])
    # consecutive steps chain, and the episode return is the sum of the per-step rewards r(s_t, a_t)
    for e, event in enumerate(episodes.episodes):
        ep_steps = steps.steps[e * horizon : (e + 1) * horizon]
        for a, b in zip(ep_steps, ep_steps[1:]):
            np.testing.assert_array_equal(a.next_obs, b.obs)
        np.testing.assert_allclose(event.returns, sum(s.reward for s in ep_steps), rtol=1e-12)
        np.testing.assert_allclose(result.returns[e], event.returns)
        assert set(event.timing) >= {"planning", "simulation", "diagnostics", "wall"}
        assert ("training" in event.timing) == (e > 0)
        assert event.timing["wall"] >= event.timing["planning"] + event.timing["simulation"]
        assert set(event.diagnostics) >= set(loop.DIAGNOSTICS)
    assert np.isnan(episodes.episodes[0].diagnostics["one_step_mse"]).all()  # no model before episode 0
    later_diag = episodes.episodes[2].diagnostics
    assert np.isfinite(later_diag["one_step_mse"]).all() and np.isfinite(later_diag["open_loop_mse"]).all()
    assert np.isnan(later_diag["nll"]).all()  # det_nn has no variance
    assert (later_diag["train_epochs"] >= 1).all()


def test_exploring_seeds_execute_the_explorers_action(monkeypatch):
    """ε = 0.5: on each step the seeds whose coin came up execute the information-gain action, the others the
    plan's first action; ε = 0: no seed explores after the random episode."""
    real_call, proposed = loop.Explorer.__call__, []

    def call(self, obs, explore):
        action = real_call(self, obs, explore)
        proposed.append(None if action is None else action.numpy().copy())
        return action

    monkeypatch.setattr(loop.Explorer, "__call__", call)
    recorder = Recorder(wants_steps=True)
    run_cell(small(model="det_ensemble", episodes=2, **{"planner.epsilon": "0.5"}), [recorder])
    later = recorder.steps[200:]
    assert len(proposed) == len(later) == 200
    mixed = 0
    for event, action in zip(later, proposed):
        assert (action is None) == (not event.explored.any())
        if action is not None:
            np.testing.assert_allclose(event.action[event.explored], action[event.explored], rtol=1e-6)
            mixed += not event.explored.all()
        np.testing.assert_allclose(event.action[~event.explored], event.plan.actions[~event.explored, 0])
    assert 0.3 < np.mean([e.explored for e in later]) < 0.7 and mixed > 10

    recorder = Recorder(wants_steps=True)
    run_cell(small(model="det_ensemble", episodes=2, **{"planner.epsilon": "0"}), [recorder])
    assert not any(e.explored.any() for e in recorder.steps[200:])


def test_probabilistic_model_reports_calibration():
    recorder = Recorder(wants_steps=True)
    run_cell(small(model="det_ensemble", episodes=2, seeds=(0,)), [recorder])
    diag = recorder.episodes[1].diagnostics
    assert np.isfinite(diag["nll"]).all() and 0 <= diag["coverage_95"][0] <= 1
    assert recorder.steps[-1].plan.epistemic.shape == (1, 5, 3)


def test_oracle_predicts_exactly():
    recorder = Recorder()
    run_cell(small(model="oracle", episodes=2, seeds=(0, 1)), [recorder])
    diag = recorder.episodes[1].diagnostics
    np.testing.assert_allclose(diag["one_step_mse"], 0, atol=1e-20)
    np.testing.assert_allclose(diag["open_loop_mse"], 0, atol=1e-20)
    assert np.isnan(diag["nll"]).all()


@pytest.mark.parametrize(
    "env, model",
    [("pendulum", "det_nn"), ("reacher", "det_ensemble"), ("reacher", "concrete_dropout"), ("reacher", "prob_ensemble"),
     ("reacher", "oracle"), ("reacher", "gp")],
)
def test_seed_independence(env, model):
    # ε raised so that seeds explore often, each on its own coin: the streams must not leak across seeds.
    # The reacher's 50-step episodes keep the stochastic models (dropout masks every pass) cheap.
    settings = {"dtype": "float64", "planner.epsilon": "0.3", "planner.n_sequences": "20", "planner.horizon": "4"}
    alone = run_cell(small(env, model, seeds=(3,), episodes=3, **settings))
    beside = run_cell(small(env, model, seeds=(0, 1, 2, 3, 4), episodes=3, **settings))
    np.testing.assert_allclose(alone.returns[:, 0], beside.returns[:, 3], rtol=0, atol=1e-6)
    assert not np.allclose(beside.returns[:, 3], beside.returns[:, 2])  # and the seeds do differ


def test_same_config_same_numbers():
    config = small(episodes=2, seeds=(0, 1))
    first, second = run_cell(config), run_cell(config)
    np.testing.assert_array_equal(first.returns, second.returns)
    assert config_hash(config) == config_hash(dataclasses.replace(config))


def test_diverging_model_fails_the_run_and_keeps_the_reported_episodes(second_fit_diverges):
    recorder = Recorder()
    with pytest.raises(ModelDiverged, match="NaN"):
        run_cell(small(episodes=4), [recorder])
    assert [e.episode for e in recorder.episodes] == [0, 1]
    assert isinstance(recorder.error, ModelDiverged) and recorder.calls[-1] == "end"


def test_random_first_episode_uses_no_model(monkeypatch):
    class Untouchable(Shift):
        def predict(self, inputs, *, variance=True):
            raise AssertionError("the model was asked in the random episode")

        def imagine(self, *args, **kwargs):
            raise AssertionError("the model was asked in the random episode")

    monkeypatch.setattr(loop, "build_model", lambda config, task, gens: Untouchable(len(gens), 3))
    result = run_cell(small(episodes=1))
    assert result.returns.shape == (1, 2) and (result.returns < 0).all()


@pytest.mark.slow
def test_oracle_with_the_papers_planner_swings_the_pendulum_up():
    config = resolve_config("pendulum", "oracle", profile="paper", seeds=(0,), episodes=11, device="cpu")
    assert config.planner == PlannerConfig(n_sequences=500, horizon=20)
    result = run_cell(config)
    planned = result.returns[1:, 0]
    print("oracle pendulum planned returns:", np.round(planned, 1), "mean", planned.mean())
    assert planned.mean() > -350


# ---------------------------------------------------------------------------------------------------------------
# Checkpoints: a cell stopped after an episode goes on from there with the same numbers


class StopAfter(BaseObserver):
    """Raises `error` once episode `k` has been reported (the loop saved its checkpoint just before)."""

    def __init__(self, k, error=KeyboardInterrupt):
        self.k, self.error = k, error

    def on_episode(self, event):
        if event.episode == self.k:
            raise self.error


@pytest.mark.parametrize("model, stop", [("det_nn", KeyboardInterrupt), ("prob_ensemble", KeyboardInterrupt),
                                         ("concrete_dropout", KeyboardInterrupt), ("gp", OSError),
                                         ("oracle", KeyboardInterrupt)])
def test_a_run_stopped_after_an_episode_resumes_from_its_checkpoint_with_the_same_numbers(tmp_path, model, stop):
    config = small(model=model, episodes=4)
    whole = run_cell(config)
    checkpoint = loop.Checkpoint(tmp_path / "cell", key="this run")
    with pytest.raises(stop):
        run_cell(config, [StopAfter(1, stop)], checkpoint)
    assert sorted(checkpoint.files()) == [1, 2]  # kept: Ctrl-C, or a failure (a full disk, say) that may not come again
    resumed = Recorder()
    result = run_cell(config, [resumed], checkpoint)
    np.testing.assert_array_equal(result.returns, whole.returns)  # bit for bit
    assert [e.episode for e in resumed.episodes] == [0, 1, 2, 3]  # the saved episodes reported again, then the rest
    assert [e.replayed for e in resumed.episodes] == [True, True, False, False]
    np.testing.assert_array_equal(resumed.episodes[1].returns, whole.returns[1])
    assert resumed.error is None and not list(tmp_path.iterdir())  # removed once the run ends


def test_a_checkpoint_of_another_key_or_damaged_is_set_aside_and_the_run_starts_over(tmp_path, capsys):
    config = small(episodes=3)
    whole = run_cell(config)
    path = tmp_path / "cell"
    with pytest.raises(KeyboardInterrupt):
        run_cell(config, [StopAfter(0)], loop.Checkpoint(path, key="old code"))
    other = Recorder()
    result = run_cell(config, [other], loop.Checkpoint(path, key="new code"))
    assert [e.episode for e in other.episodes] == [0, 1, 2]
    np.testing.assert_array_equal(result.returns, whole.returns)
    err = capsys.readouterr().err
    assert f"checkpoint {path}.1.pt is not used: it belongs to another configuration" in err and "set aside" in err
    assert (tmp_path / "cell.1.pt.set-aside").exists()
    (tmp_path / "cell.1.pt").write_bytes(b"not a checkpoint")
    result = run_cell(config, [], loop.Checkpoint(path, key="new code"))
    assert "is not a checkpoint of tensors and plain values" in capsys.readouterr().err
    np.testing.assert_array_equal(result.returns, whole.returns)


class Payload:
    """What a hostile checkpoint holds: unpickling it would create `marker` (as `os.system(...)` would run)."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
@pytest.mark.parametrize("how", ["pickle", "torch.save"])
def test_a_malicious_checkpoint_executes_nothing(tmp_path, capsys, how):
    import pickle

    marker = tmp_path / "it ran"
    file = tmp_path / "cell.1.pt"
    state = {"format": loop.CHECKPOINT_FORMAT, "key": "k", "episodes": 1, "model": Payload(marker)}
    if how == "pickle":
        file.write_bytes(pickle.dumps(state))
    else:
        torch.save(state, file)
    config = small(episodes=2)
    recorder = Recorder()
    run_cell(config, [recorder], loop.Checkpoint(tmp_path / "cell", key="k"))
    assert not marker.exists()
    assert [e.replayed for e in recorder.episodes] == [False, False]  # started over
    assert "is not a checkpoint of tensors and plain values" in capsys.readouterr().err


@pytest.mark.parametrize("forge", ["episodes 99", "episodes 5", "returns of another shape", "one seed's streams",
                                   "other weights' shape"])
def test_a_checkpoint_that_does_not_fit_the_cell_is_set_aside_and_the_run_starts_over(tmp_path, capsys, forge):
    config = small(episodes=4)
    whole = run_cell(config)
    path = tmp_path / "cell"
    with pytest.raises(KeyboardInterrupt):
        run_cell(config, [StopAfter(1)], loop.Checkpoint(path, key="k"))
    state = torch.load(tmp_path / "cell.2.pt", weights_only=True)
    for file in tmp_path.iterdir():
        file.unlink()
    episodes = {"episodes 99": 99, "episodes 5": 5}.get(forge, 2)
    state["episodes"] = episodes
    if forge == "returns of another shape":
        state["result"]["returns"] = state["result"]["returns"][:1]
    elif forge == "one seed's streams":
        state["streams"] = state["streams"][:1]
    elif forge == "other weights' shape":
        state["model"]["weights"][0] = state["model"]["weights"][0][:, :-1]
    torch.save(state, tmp_path / f"cell.{episodes}.pt")
    recorder = Recorder()
    result = run_cell(config, [recorder], loop.Checkpoint(path, key="k"))
    np.testing.assert_array_equal(result.returns, whole.returns)
    assert not any(e.replayed for e in recorder.episodes)
    assert f"checkpoint {path}.{episodes}.pt is not used: it does not fit this cell" in capsys.readouterr().err


def checkpoint_of(tmp_path, config, stop_after=1):
    """The checked checkpoint a run of `config` stopped after episode `stop_after` leaves, as bench sees it."""
    records = []

    class Keep(BaseObserver):
        def on_episode(self, event):
            records.append(event.checkpoint)

    with pytest.raises(KeyboardInterrupt):
        run_cell(config, [Keep(), StopAfter(stop_after)], loop.Checkpoint(tmp_path / "cell", key="k"))
    name, episodes, sha256 = records[-1]
    return loop.Checkpoint(tmp_path / "cell", key="k", record=loop.CheckpointRecord(episodes, sha256), checked=True)


def flipped(file, bit):
    data = bytearray(file.read_bytes())
    data[bit // 8] ^= 1 << (bit % 8)
    file.write_bytes(bytes(data))


def test_a_flipped_bit_in_a_checkpoint_gives_the_uninterrupted_numbers_or_a_warning_and_a_fresh_start(tmp_path, capsys):
    config = small(episodes=3)
    whole = run_cell(config)
    checkpoint = checkpoint_of(tmp_path, config)
    file = checkpoint.file(checkpoint.record.episodes)
    good = file.read_bytes()
    for bit in np.random.default_rng(0).choice(8 * len(good), size=3, replace=False):
        file.write_bytes(good)
        flipped(file, int(bit))
        capsys.readouterr()
        recorder = Recorder()
        result = run_cell(config, [recorder], checkpoint)
        np.testing.assert_array_equal(result.returns, whole.returns)
        assert not any(e.replayed for e in recorder.episodes)
        assert "its bytes are not those the results store recorded" in capsys.readouterr().err
    file.write_bytes(good)  # and the recorded bytes resume
    recorder = Recorder()
    np.testing.assert_array_equal(run_cell(config, [recorder], checkpoint).returns, whole.returns)
    assert [e.replayed for e in recorder.episodes] == [True, True, False]


@pytest.mark.slow
def test_every_flipped_bit_of_a_small_checkpoint_is_caught(tmp_path, capsys):
    config = small(episodes=2, **{"model.hidden": "2", "buffer_size": "20", "episode_steps": "10"})
    checkpoint = checkpoint_of(tmp_path, config, stop_after=0)
    file = checkpoint.file(1)
    good = file.read_bytes()
    assert checkpoint.parse(good, file)["episodes"] == 1
    for bit in range(8 * len(good)):
        data = bytearray(good)
        data[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(loop.CheckpointError, match="its bytes are not those the results store recorded"):
            checkpoint.parse(bytes(data), file)


def test_a_model_that_does_not_declare_its_state_runs_without_checkpoints_and_so_do_recordings(tmp_path, monkeypatch,
                                                                                              capsys):
    real_build = loop.build_model

    def undeclared(config, task, generators):
        model = real_build(config, task, generators)
        model.state_attributes = None  # as a plugin model that says nothing about its state
        return model

    monkeypatch.setattr(loop, "build_model", undeclared)
    recorder = Recorder()
    run_cell(small(episodes=3), [recorder], loop.Checkpoint(tmp_path / "cell", key="k"))
    assert "does not declare its state" in capsys.readouterr().err and [e.episode for e in recorder.episodes] == [0, 1, 2]
    assert not list(tmp_path.iterdir())
    monkeypatch.undo()
    path = tmp_path / "cell"
    saves = []
    monkeypatch.setattr(loop.Checkpoint, "save", lambda self, state: saves.append(state))
    run_cell(small(episodes=2), [Recorder(wants_steps=True)], loop.Checkpoint(path, key="k"))
    assert saves == []  # a recording's steps of the saved episodes could not be given again


def test_a_state_read_onto_the_cpu_goes_to_the_models_device_as_leaf_tensors():
    """A checkpoint is read onto the CPU; a CUDA model's restored parameters must again be leaves on its device,
    with their requires_grad, or its optimiser would update copies (the 'meta' device stands in for a GPU)."""
    from mbrl_mujoco.models.base import on_device

    weight, steps = torch.ones(2, 3, requires_grad=True), torch.zeros(2, dtype=torch.long)
    moved = on_device({"weights": [weight], "t": steps, "n": 3, "none": None}, torch.device("meta"))
    assert moved["weights"][0].device.type == "meta" and moved["weights"][0].is_leaf
    assert moved["weights"][0].requires_grad and not moved["t"].requires_grad
    assert moved["n"] == 3 and moved["none"] is None
    assert on_device(weight, torch.device("cpu")) is weight  # already there: the very tensor


class DeclaredRidge(DynamicsModel):
    """A plugin's model that declares its state: a ridge fit per seed, its weights unset before the first fit."""

    state_attributes = ("w",)

    def fit(self, inputs, targets):
        x = torch.cat([inputs, torch.ones_like(inputs[..., :1])], -1)
        self.w = torch.linalg.solve(x.mT @ x + 1e-3 * torch.eye(x.shape[-1], dtype=x.dtype), x.mT @ targets)
        return FitReport(np.ones(self.n_seeds), np.zeros(self.n_seeds), np.zeros(self.n_seeds))

    def predict(self, inputs, *, variance=True):
        return Prediction(torch.cat([inputs, torch.ones_like(inputs[..., :1])], -1) @ self.w, None, None)


def test_a_plugin_model_that_declares_its_state_resumes_from_its_checkpoint_with_the_same_numbers(tmp_path):
    config = small(model="test_loop:DeclaredRidge", episodes=3)
    whole = run_cell(config)
    checkpoint = loop.Checkpoint(tmp_path / "cell", key="k")
    with pytest.raises(KeyboardInterrupt):
        run_cell(config, [StopAfter(1)], checkpoint)
    resumed = Recorder()
    np.testing.assert_array_equal(run_cell(config, [resumed], checkpoint).returns, whole.returns)
    assert [e.replayed for e in resumed.episodes] == [True, True, False]


def test_a_model_whose_state_is_not_plain_runs_without_checkpoints_and_says_where(tmp_path, capsys):
    class Opaque(DeclaredRidge):
        def fit(self, inputs, targets):
            report = super().fit(inputs, targets)
            self.w = [self.w, object()]  # as a plugin holding, say, a solver's handle among its weights
            return report

        def predict(self, inputs, *, variance=True):
            w = self.w[0] if isinstance(self.w, list) else self.w
            return Prediction(torch.cat([inputs, torch.ones_like(inputs[..., :1])], -1) @ w, None, None)

    recorder = Recorder()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(loop, "build_model", lambda config, task, generators: Opaque.for_task(
            task, config=config.model, generators=list(generators), device="cpu", dtype=config.torch_dtype))
        run_cell(small(episodes=3), [recorder], loop.Checkpoint(tmp_path / "cell", key="k"))
    err = capsys.readouterr().err
    assert "state.model.w[1] (a object) is neither a tensor nor a plain value" in err and "this run keeps none" in err
    assert [e.episode for e in recorder.episodes] == [0, 1, 2] and not list(tmp_path.glob("*.part"))
