"""The four NN-based models on a 1-D toy: fit, epistemic uncertainty away from the data, concrete dropout's learnt
rate and heteroscedastic noise, the prediction paths, standardisation, and the registry."""

from __future__ import annotations

import math

import pytest
import torch

from mbrl_mujoco.config import ModelConfig, TrainConfig
from mbrl_mujoco.models import DynamicsModel, model_class
from mbrl_mujoco.models.standardize import Standardizer
from mbrl_mujoco.tasks import get_task

NN_MODELS = ("det_nn", "det_ensemble", "anchored_ensemble", "concrete_dropout")
UNCERTAIN_MODELS = ("det_ensemble", "anchored_ensemble", "concrete_dropout")
F64 = torch.float64
NOISE_STD = 0.1



def sin_data(n: int, *, noise=lambda x: NOISE_STD, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """`(1 × n × 1)` inputs uniform on [−1, 1] and targets sin(3x) + noise(x)·ε, float64."""
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(1, n, 1, generator=g, dtype=F64) * 2 - 1
    return x, torch.sin(3 * x) + noise(x) * torch.randn(1, n, 1, generator=g, dtype=F64)


def make(name: str, *, hidden, epochs: int, patience: int | None = None, seed: int = 1, **options) -> DynamicsModel:
    train = TrainConfig(max_epochs=epochs, patience=patience or epochs)
    config = ModelConfig(name, hidden=hidden, members=5, train=train, **options)
    return model_class(name)(in_dim=1, out_dim=1, config=config, generators=[torch.Generator().manual_seed(seed)], dtype=F64)


# Toy settings: wide enough and long enough that every model fits sin(3x) on 300 points; concrete dropout needs
# more width because its masks perturb every layer.
TOY = {
    "det_nn": dict(hidden=(50, 50), epochs=100),
    "det_ensemble": dict(hidden=(50, 50), epochs=100),
    "anchored_ensemble": dict(hidden=(50, 50), epochs=100),
    "concrete_dropout": dict(hidden=(128, 128), epochs=100),
}
GRID = torch.linspace(-1, 1, 101, dtype=F64).view(1, -1, 1)
FAR = torch.full((1, 1, 1), 3.0, dtype=F64)


@pytest.fixture(scope="module")
def fitted():
    """Each model fitted once on the 300-point homoscedastic toy (shared by the tests below)."""
    x, y = sin_data(300)
    models = {}
    for name in NN_MODELS:
        models[name] = make(name, **TOY[name])
        models[name].fit(x, y)
    return models


@pytest.mark.parametrize("name", NN_MODELS)
def test_fits_the_noisy_sine(fitted, name):
    """The fitted mean is closer to the truth than the data are: its mean squared error against sin(3x) on
    [−1, 1] is below the noise variance σ² = 0.01 (a constant predictor scores about 0.5)."""
    error = (fitted[name].predict(GRID, variance=False).mean - torch.sin(3 * GRID)).square().mean()
    assert error < NOISE_STD**2


@pytest.mark.parametrize("name", UNCERTAIN_MODELS)
def test_epistemic_uncertainty_grows_away_from_the_data(fitted, name):
    inside = fitted[name].predict(GRID).epistemic.mean()
    far = fitted[name].predict(FAR).epistemic.mean()
    assert far >= 5 * inside > 0


def test_det_nn_reports_no_uncertainty(fitted):
    prediction = fitted["det_nn"].predict(GRID)
    assert prediction.epistemic is None and prediction.aleatoric is None


@pytest.mark.parametrize("name", NN_MODELS)
def test_lean_path_gives_the_same_mean(fitted, name):
    """predict(variance=False), the planner's path, returns the same mean (same masks) and no variances."""
    model = fitted[name]
    states = [g.get_state() for g in model.generators]
    full = model.predict(GRID)
    for g, state in zip(model.generators, states):
        g.set_state(state)
    lean = model.predict(GRID, variance=False)
    assert lean.epistemic is None and lean.aleatoric is None
    torch.testing.assert_close(lean.mean, full.mean, atol=1e-12, rtol=0)


def test_ensemble_statistics_are_over_members(fitted):
    """Mean = member mean, epistemic = population variance of the member means."""
    model = fitted["det_ensemble"]
    members = model.member_predictions(GRID)
    prediction = model.predict(GRID)
    torch.testing.assert_close(prediction.mean, members.mean(dim=1))
    torch.testing.assert_close(prediction.epistemic, ((members - members.mean(dim=1, keepdim=True)) ** 2).mean(dim=1))


def test_mc_dropout_prediction_matches_a_loop_over_passes(fitted):
    """The T passes run as one call over T·B rows; the statistics equal those of the T row blocks one by one."""
    model = fitted["concrete_dropout"]
    t, b = model.config.mc_samples, GRID.shape[1]
    state = model.generators[0].get_state()
    prediction = model.predict(GRID)
    model.generators[0].set_state(state)
    with torch.no_grad():
        means, log_vars = model.forward(GRID.repeat(1, t, 1), [True], variance=True, passes=t)
    passes = [means[:, k * b : (k + 1) * b] for k in range(t)]
    variances = [log_vars[:, k * b : (k + 1) * b].exp() for k in range(t)]
    mean = sum(passes) / t
    torch.testing.assert_close(prediction.mean, mean)
    torch.testing.assert_close(prediction.epistemic, sum((p - mean) ** 2 for p in passes) / t)
    torch.testing.assert_close(prediction.aleatoric, sum(variances) / t)
    assert all(not torch.equal(passes[0], p) for p in passes[1:])  # every pass has its own masks


def test_mc_dropout_pass_is_one_sampled_network(fitted):
    """At prediction all rows of a pass share its masks (one network sample per pass); in training every row has
    its own."""
    model = fitted["concrete_dropout"]
    t, same = model.config.mc_samples, GRID[:, :1].expand(-1, 6, -1)
    with torch.no_grad():
        shared, _ = model.forward(same.repeat(1, t, 1), [True], variance=False, passes=t)
        per_row, _ = model.forward(same.repeat(1, t, 1), [True], variance=False)
    blocks = shared.view(1, t, 6, -1)
    torch.testing.assert_close(blocks, blocks[:, :, :1].expand_as(blocks), rtol=0, atol=0)
    assert not torch.equal(blocks[:, 0], blocks[:, 1])
    assert not torch.equal(per_row[:, 0], per_row[:, 1])


# --- concrete dropout's learnt rate and noise model ----------------------------------------------------------


def heteroscedastic(x: torch.Tensor) -> torch.Tensor:
    """Noise std 0.02 at x = −1 growing linearly to 0.32 at x = 1."""
    return 0.02 + 0.15 * (x + 1)


@pytest.fixture(scope="module")
def dropout_by_data_size():
    """Concrete dropout on 100 and 2000 heteroscedastic points, each for about 900 optimiser steps."""
    models = {}
    for n, epochs in ((100, 300), (2000, 16)):
        models[n] = make("concrete_dropout", hidden=(64, 64), epochs=epochs)
        models[n].fit(*sin_data(n, noise=heteroscedastic))
    return models


def test_learnt_dropout_rate_falls_as_data_grows(dropout_by_data_size):
    """With 20× more data the regulariser (∝ 1/N) weighs less against the likelihood, so every layer keeps
    more units."""
    small, large = (dropout_by_data_size[n].dropout_rates[0] for n in (100, 2000))
    assert (large < small).all()
    assert large.mean() < 0.8 * small.mean()


def test_aleatoric_variance_follows_the_noise_level(dropout_by_data_size):
    """True noise variance is 34× larger at x = 0.8 than at x = −0.8; the prediction must show a clear factor."""
    model = dropout_by_data_size[2000]
    aleatoric = model.predict(torch.tensor([[[-0.8], [0.8]]], dtype=F64)).aleatoric.flatten()
    assert aleatoric[1] > 3 * aleatoric[0]
    assert aleatoric[1] == pytest.approx(float(heteroscedastic(torch.tensor(0.8))) ** 2, rel=0.5)


# --- standardisation ------------------------------------------------------------------------------------------


def test_standardizer_round_trip_and_constant_dimensions():
    g = torch.Generator().manual_seed(0)
    data = torch.randn(2, 50, 3, generator=g, dtype=F64) * torch.tensor([1.0, 100.0, 0.0], dtype=F64) + 7
    scaler = Standardizer.fit(data)
    z = scaler.encode(data)
    torch.testing.assert_close(z[..., :2].mean(dim=1), torch.zeros(2, 2, dtype=F64))
    torch.testing.assert_close(z[..., :2].std(dim=1, correction=0), torch.ones(2, 2, dtype=F64))
    assert (scaler.std[..., 2] == 1).all()  # a constant dimension is shifted, not blown up
    torch.testing.assert_close(scaler.decode(z), data)
    torch.testing.assert_close(scaler.decode_variance(torch.ones_like(z)), scaler.std.square().expand_as(z))
    identity = Standardizer.identity(2, 3, dtype=F64)
    torch.testing.assert_close(identity.decode(identity.encode(data)), data)


@pytest.mark.parametrize("name", ["det_ensemble", "concrete_dropout"])
def test_standardised_model_is_invariant_to_the_data_units(name):
    """With standardisation on, data in other units (x → 50x − 3, y → 1000y + 20) are the same standardised
    problem: predictions come back as exactly 1000·mean + 20 and 1000²·variance."""
    x, y = sin_data(120)
    settings = dict(hidden=(16, 16), epochs=5, standardize=True)
    plain, scaled = make(name, **settings), make(name, **settings)
    plain.fit(x, y)
    scaled.fit(50 * x - 3, 1000 * y + 20)
    a, b = plain.predict(GRID), scaled.predict(50 * GRID - 3)
    torch.testing.assert_close(b.mean, 1000 * a.mean + 20, rtol=1e-9, atol=1e-6)
    torch.testing.assert_close(b.epistemic, 1000**2 * a.epistemic, rtol=1e-7, atol=1e-6)
    if a.aleatoric is not None:
        torch.testing.assert_close(b.aleatoric, 1000**2 * a.aleatoric, rtol=1e-7, atol=1e-6)


# --- registry and protocol ------------------------------------------------------------------------------------


def test_ensembles_refuse_a_single_member():
    config = ModelConfig("det_ensemble", hidden=(8,), members=1)
    with pytest.raises(ValueError, match="members"):
        model_class("det_ensemble")(in_dim=1, out_dim=1, config=config, generators=[torch.Generator()])
    with pytest.raises(ValueError, match="hidden"):
        model_class("det_nn")(in_dim=1, out_dim=1, config=ModelConfig("det_nn"), generators=[torch.Generator()])


@pytest.mark.parametrize("name", NN_MODELS)
def test_imagine_rolls_out_the_mean_for_a_task(name):
    """Through the protocol: built for a task from the registry, batched over S = 2 seeds, float32."""
    task = get_task("pendulum")
    config = ModelConfig(name, hidden=(16, 16), members=3, mc_samples=4, train=TrainConfig(max_epochs=2))
    model = model_class(name).for_task(task, config=config, generators=[torch.Generator().manual_seed(s) for s in (0, 1)])
    d, a = task.obs_dim, task.act_dim
    g = torch.Generator().manual_seed(0)
    report = model.fit(torch.randn(2, 64, d + a, generator=g), torch.randn(2, 64, d, generator=g) * 0.1)
    assert report.epochs.shape[0] == 2
    obs, actions = torch.randn(2, d, generator=g), torch.rand(2, 10, 5, a, generator=g)
    states = [gen.get_state() for gen in model.generators]  # concrete dropout's masks come from them
    predicted = model.imagine(obs, actions)
    assert predicted.shape == (2, 10, 5, d) and predicted.dtype == torch.float32
    assert torch.isfinite(predicted).all()
    for gen, state in zip(model.generators, states):
        gen.set_state(state)
    first = obs[:, None] + model.predict(torch.cat([obs[:, None].expand(-1, 10, -1), actions[:, :, 0]], -1), variance=False).mean
    torch.testing.assert_close(predicted[:, :, 0], first)


def test_paper_sizes_build():
    """The paper's largest network (concrete dropout, 3 × 1024, half_cheetah 23 → 17) builds and predicts."""
    from mbrl_mujoco.config import PAPER_HIDDEN

    layers, width = PAPER_HIDDEN["half_cheetah"]["concrete_dropout"]
    config = ModelConfig("concrete_dropout", hidden=(width,) * layers, mc_samples=2)
    model = model_class("concrete_dropout")(in_dim=23, out_dim=17, config=config, generators=[torch.Generator()])
    assert model.dropout_rates.shape == (1, layers + 2)
    assert torch.allclose(model.dropout_rates, torch.tensor(0.1))
    assert model.predict(torch.zeros(1, 3, 23)).mean.shape == (1, 3, 17)


# --- the Bayesian losses and concrete dropout's fast path, against their formulas --------------------------------


def _perturbed(model, seed=3):
    """`model` with every trainable tensor moved by N(0, 0.1²), so that penalties are not zero."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.1 * torch.randn(p.shape, generator=g, dtype=p.dtype))
    return model


def test_anchored_objective_is_mse_plus_the_anchor_penalty():
    """MSE + Σ_l Γ_l ‖θ_l − θ_anc,l‖² / N per member, Γ_l = 1e-3 / σ²_l, σ² = 20 / in_dim for the first layer and
    1 / fan_in after; each member starts at its anchor."""
    in_dim, hidden, members = 3, (7, 5), 4
    config = ModelConfig("anchored_ensemble", hidden=hidden, members=members)
    model = model_class("anchored_ensemble")(in_dim=in_dim, out_dim=2, config=config,
                                             generators=[torch.Generator().manual_seed(s) for s in (0, 1)], dtype=F64)
    for p, anchor in zip(model.parameters(), model.anchors):
        assert torch.equal(p.detach(), anchor)
    _perturbed(model)
    model.n_data = 40
    g = torch.Generator().manual_seed(0)
    x, y = torch.randn(2, 9, in_dim, generator=g, dtype=F64), torch.randn(2, 9, 2, generator=g, dtype=F64)
    with torch.no_grad():
        got = model.objective(x, y, torch.ones(2 * members, dtype=torch.bool))
    fan_ins = [in_dim, *hidden]
    for s in range(2):
        for e in range(members):
            k = s * members + e
            h = x[s]
            for layer, (w, b) in enumerate(zip(model.weights, model.biases)):
                h = h @ w[k] + b[k]
                h = torch.relu(h) if layer < len(hidden) else h
            mse = ((h - y[s]) ** 2).sum(dim=1).mean()
            penalty = 0.0
            for layer, fan_in in enumerate(fan_ins):
                var = 20.0 / in_dim if layer == 0 else 1.0 / fan_in
                for params, anchors in ((model.weights, model.anchors[:3]), (model.biases, model.anchors[3:])):
                    penalty += 1e-3 / var * ((params[layer][k] - anchors[layer][k]) ** 2).sum()
            torch.testing.assert_close(got[k], mse + penalty / 40)


def test_concrete_dropout_regulariser_by_hand():
    """Σ over dropout layers of l²/N · ‖W‖² / (1 − p) + 2/N · fan_in · (p log p + (1 − p) log(1 − p))."""
    config = ModelConfig("concrete_dropout", hidden=(6, 4))
    model = model_class("concrete_dropout")(in_dim=3, out_dim=2, config=config,
                                            generators=[torch.Generator().manual_seed(s) for s in (0, 1)], dtype=F64)
    _perturbed(model)
    model.n_data = 50
    with torch.no_grad():
        got = model.regularizer()
    for s in range(2):
        expected = 0.0
        for layer, w in enumerate(model.weights):  # hidden layers, mean head, log-variance head
            p = torch.sigmoid(model.p_logit[s, layer]).item()
            fan_in = w.shape[1]
            expected += 1e-8 / 50 * (w[s] ** 2).sum().item() / (1 - p)
            expected += 2 / 50 * fan_in * (p * math.log(p) + (1 - p) * math.log(1 - p))
        assert math.isclose(got[s].item(), expected, rel_tol=1e-12)


@pytest.mark.parametrize("passes", [None, 4])
@pytest.mark.parametrize("variance", [False, True])
def test_concrete_dropout_in_place_path_equals_the_training_formula(passes, variance):
    """The no-grad forward (masks computed in place, 1/(1 − p) moved onto the weights) gives the training path's
    numbers from the same random draws, per row and per pass, on both sides of the weights/activations switch."""
    config = ModelConfig("concrete_dropout", hidden=(8, 8))
    model = model_class("concrete_dropout")(in_dim=3, out_dim=2, config=config,
                                            generators=[torch.Generator().manual_seed(s) for s in (0, 1)], dtype=F64)
    _perturbed(model)
    for rows in (4, 40):  # fewer and more rows than the layers' widths
        x = torch.randn(2, rows, 3, generator=torch.Generator().manual_seed(rows), dtype=F64)
        states = [g.get_state() for g in model.generators]
        with torch.no_grad():
            fast = model.forward(x, [True, False], variance=variance, passes=passes)
        for g, state in zip(model.generators, states):
            g.set_state(state)
        with torch.enable_grad():
            slow = model.forward(x, [True, False], variance=variance, passes=passes)
        torch.testing.assert_close(fast[0], slow[0].detach())
        assert (fast[1] is None) == (not variance)
        if variance:
            torch.testing.assert_close(fast[1], slow[1].detach())
        torch.testing.assert_close(x, torch.randn(2, rows, 3, generator=torch.Generator().manual_seed(rows), dtype=F64))
