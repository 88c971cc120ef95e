"""The five NN-based models on a 1-D toy: fit, epistemic uncertainty away from the data, concrete dropout's learnt
rate and heteroscedastic noise, the prediction paths, standardisation, and the registry; the losses, the
initialisations and the prediction masks against hand computations, under our settings and the authors'."""

from __future__ import annotations

import math

import pytest
import torch

from mbrl_mujoco.config import ModelConfig, TrainConfig
from mbrl_mujoco.models import DynamicsModel, model_class
from mbrl_mujoco.models.base import check_finite
from mbrl_mujoco.models.mlp import HE_NORMAL_STD_CORRECTION
from mbrl_mujoco.models.standardize import Standardizer
from mbrl_mujoco.tasks import get_task

from authors import AUTHORS_MODEL, AUTHORS_TRAIN, NN_MODELS

UNCERTAIN_MODELS = ("det_ensemble", "anchored_ensemble", "concrete_dropout", "prob_ensemble")
F64 = torch.float64
NOISE_STD = 0.1

CAPACITY = 2000



def sin_data(n: int, *, noise=lambda x: NOISE_STD, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """`(1 × n × 1)` inputs uniform on [−1, 1] and targets sin(3x) + noise(x)·ε, float64."""
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(1, n, 1, generator=g, dtype=F64) * 2 - 1
    return x, torch.sin(3 * x) + noise(x) * torch.randn(1, n, 1, generator=g, dtype=F64)


def make(name: str, *, hidden, epochs: int, patience: int | None = None, seed: int = 1, settings: str = "ours",
         **options) -> DynamicsModel:
    authors = settings == "authors"
    train = TrainConfig(max_epochs=epochs, patience=patience or epochs, **(AUTHORS_TRAIN if authors else {}))
    config = ModelConfig(name, hidden=hidden, members=5, train=train, **{**(AUTHORS_MODEL[name] if authors else {}), **options})
    return model_class(name)(in_dim=1, out_dim=1, config=config, generators=[torch.Generator().manual_seed(seed)],
                             dtype=F64, capacity=CAPACITY)


# Toy settings: wide enough and long enough that every model fits sin(3x) on 300 points; concrete dropout needs
# more width because its masks perturb every layer.
TOY = {
    "det_nn": dict(hidden=(50, 50), epochs=100),
    "det_ensemble": dict(hidden=(50, 50), epochs=100),
    "anchored_ensemble": dict(hidden=(50, 50), epochs=100),
    "concrete_dropout": dict(hidden=(128, 128), epochs=100),
    "prob_ensemble": dict(hidden=(50, 50), epochs=100),
}
GRID = torch.linspace(-1, 1, 101, dtype=F64).view(1, -1, 1)
FAR = torch.full((1, 1, 1), 3.0, dtype=F64)


def _fit_all(settings: str) -> dict[str, DynamicsModel]:
    x, y = sin_data(300)
    models = {}
    for name in NN_MODELS:
        models[name] = make(name, settings=settings, **TOY[name])
        models[name].fit(x, y)
    return models


@pytest.fixture(scope="module")
def fitted():
    """Each model fitted once on the 300-point homoscedastic toy (shared by the tests below)."""
    return _fit_all("ours")


@pytest.fixture(scope="module")
def fitted_by_settings(fitted):
    """`fitted`, and the same under the authors' settings, by settings name."""
    return {"ours": fitted, "authors": _fit_all("authors")}


@pytest.mark.parametrize("settings", ["ours", "authors"])
@pytest.mark.parametrize("name", NN_MODELS)
def test_fits_the_noisy_sine(fitted_by_settings, name, settings):
    """The fitted mean is closer to the truth than the data are: its mean squared error against sin(3x) on
    [−1, 1] is below the noise variance σ² = 0.01 (a constant predictor scores about 0.5)."""
    model = fitted_by_settings[settings][name]
    error = (model.predict(GRID, variance=False).mean - torch.sin(3 * GRID)).square().mean()
    assert error < NOISE_STD**2


@pytest.mark.parametrize("settings", ["ours", "authors"])
@pytest.mark.parametrize("name", UNCERTAIN_MODELS)
def test_epistemic_uncertainty_grows_away_from_the_data(fitted_by_settings, name, settings):
    model = fitted_by_settings[settings][name]
    inside = model.predict(GRID).epistemic.mean()
    far = model.predict(FAR).epistemic.mean()
    assert far >= 5 * inside > 0


def test_det_nn_reports_no_uncertainty(fitted):
    prediction = fitted["det_nn"].predict(GRID)
    assert prediction.epistemic is None and prediction.aleatoric is None


@pytest.mark.parametrize("settings", ["ours", "authors"])
@pytest.mark.parametrize("name", NN_MODELS)
def test_lean_path_gives_the_same_mean(fitted_by_settings, name, settings):
    """predict(variance=False), the planner's path, returns the same mean (same masks) and no variances."""
    model = fitted_by_settings[settings][name]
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
    layers, width = model_class("concrete_dropout").paper_hidden["half_cheetah"]
    config = ModelConfig("concrete_dropout", hidden=(width,) * layers, mc_samples=2)
    model = model_class("concrete_dropout")(in_dim=23, out_dim=17, config=config, generators=[torch.Generator()])
    assert model.dropout_rates.shape == (1, layers + 2)
    assert torch.allclose(model.dropout_rates, torch.tensor(0.1))
    assert model.predict(torch.zeros(1, 3, 23)).mean.shape == (1, 3, 17)


# --- the Bayesian losses and concrete dropout's fast path, against their formulas --------------------------------


def _perturbed(model, seed=3, scale=0.1):
    """`model` with every trainable tensor moved by N(0, scale²), so that penalties are not zero."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(scale * torch.randn(p.shape, generator=g, dtype=p.dtype))
    return model


def _stacked_by_hand(model, k, x):
    """Member k's MLP output for its rows `x (b × in)`, layer by layer with plain matrix products."""
    h = x
    for layer, (w, b) in enumerate(zip(model.weights, model.biases)):
        h = h @ w[k] + b[k]
        h = torch.relu(h) if layer < len(model.weights) - 1 else h
    return h


@pytest.mark.parametrize("settings", ["ours", "authors"])
def test_anchored_objective_is_mse_plus_the_anchor_penalty(settings):
    """MSE + Σ_tensors λ_l ‖θ_l − θ_anc,l‖² / N per member, σ² = 20 / in_dim for the first layer and 1 / fan_in
    after. Ours: λ_l = 1e-3 / σ²_l, N = the fit's rows, the MSE summed over outputs, an output bias, each member
    starting at its anchor. The authors': λ_l = 1e-3 / (out_dim · σ²_l), N = the capacity 2000, the MSE averaged
    over outputs, no output bias, and a second draw from the prior as the start."""
    authors = settings == "authors"
    in_dim, hidden, members, out_dim = 3, (7, 5), 4, 2
    config = ModelConfig("anchored_ensemble", hidden=hidden, members=members, **(AUTHORS_MODEL["anchored_ensemble"] if authors else {}))
    model = model_class("anchored_ensemble")(in_dim=in_dim, out_dim=out_dim, config=config, capacity=CAPACITY,
                                             generators=[torch.Generator().manual_seed(s) for s in (0, 1)], dtype=F64)
    fan_ins = [in_dim, *hidden]
    variances = [20.0 / in_dim if layer == 0 else 1.0 / fan_in for layer, fan_in in enumerate(fan_ins)]
    n_biases = 2 if authors else 3
    assert len(model.parameters()) == len(model.anchors) == 3 + n_biases
    # The draws, seed by seed from its own generator: tensor by tensor (W₀, b₀, W₁, …), the anchor and then (the
    # authors') the initial value, each N(0, σ²_l); the authors' output layer has no bias and draws none.
    for s in (0, 1):
        g = torch.Generator().manual_seed(s)
        shapes = [((fan_in, fan_out), (1, fan_out)) for fan_in, fan_out in zip(fan_ins, [*hidden, out_dim])]
        for layer, (w_shape, b_shape) in enumerate(shapes):
            std = math.sqrt(variances[layer])
            for kind, shape in (("w", w_shape), ("b", b_shape)):
                if kind == "b" and layer == 2 and authors:
                    continue
                index = layer if kind == "w" else 3 + layer
                rows = slice(s * members, (s + 1) * members)
                anchor = torch.randn(members, *shape, generator=g, dtype=F64) * std
                assert torch.equal(model.anchors[index][rows], anchor)
                start = torch.randn(members, *shape, generator=g, dtype=F64) * std if authors else anchor
                assert torch.equal(model.parameters()[index].detach()[rows], start)
    if authors:
        assert not model.biases[-1].requires_grad and not model.biases[-1].any()
    _perturbed(model)
    model.n_data = 40
    g = torch.Generator().manual_seed(0)
    x, y = torch.randn(2, 9, in_dim, generator=g, dtype=F64), torch.randn(2, 9, out_dim, generator=g, dtype=F64)
    with torch.no_grad():
        got = model.objective(x, y, torch.ones(2, dtype=torch.bool))
    n = CAPACITY if authors else 40
    for s in range(2):
        for e in range(members):
            k = s * members + e
            squared = (_stacked_by_hand(model, k, x[s]) - y[s]) ** 2
            mse = (squared.mean(dim=1) if authors else squared.sum(dim=1)).mean()
            penalty = 0.0
            for layer in range(3):
                lam = 1e-3 / (out_dim * variances[layer]) if authors else 1e-3 / variances[layer]
                penalty += lam * ((model.weights[layer][k] - model.anchors[layer][k]) ** 2).sum()
                if layer < n_biases:
                    penalty += lam * ((model.biases[layer][k] - model.anchors[3 + layer][k]) ** 2).sum()
            torch.testing.assert_close(got[k], mse + penalty / n)


def test_capacity_as_n_needs_the_capacity():
    for name in ("anchored_ensemble", "concrete_dropout"):
        config = ModelConfig(name, hidden=(4,), members=2, regularizer_n="capacity")
        with pytest.raises(ValueError, match="regularizer_n = 'capacity' needs the replay buffer's capacity"):
            model_class(name)(in_dim=1, out_dim=1, config=config, generators=[torch.Generator()])
        model_class(name)(in_dim=1, out_dim=1, config=config, generators=[torch.Generator()], capacity=10)


@pytest.mark.parametrize("reduction", ["sum", "mean"])
@pytest.mark.parametrize("name", ["det_nn", "det_ensemble"])
def test_mse_by_hand_with_shared_and_per_member_rows(name, reduction):
    """The MSE per member: squared error summed ('sum') or averaged ('mean', Keras' mean_squared_error) over the
    outputs, averaged over rows; for rows `(S × b × in)` shared by a seed's members and for rows `(S·E × b × in)`,
    each member its own."""
    members = 3 if name == "det_ensemble" else 1
    config = ModelConfig(name, hidden=(6, 5), members=members, loss_reduction=reduction)
    model = _perturbed(model_class(name)(in_dim=3, out_dim=2, config=config,
                                         generators=[torch.Generator().manual_seed(s) for s in (0, 1)], dtype=F64))
    g = torch.Generator().manual_seed(1)
    shared = torch.randn(2, 8, 3, generator=g, dtype=F64), torch.randn(2, 8, 2, generator=g, dtype=F64)
    own = torch.randn(2 * members, 8, 3, generator=g, dtype=F64), torch.randn(2 * members, 8, 2, generator=g, dtype=F64)
    with torch.no_grad():
        for (x, y), per_member in ((shared, False), (own, True)):
            got = model.objective(x, y, torch.ones(2, dtype=torch.bool))
            for k in range(2 * members):
                row = k if per_member else k // members
                squared = (_stacked_by_hand(model, k, x[row]) - y[row]) ** 2
                expected = (squared.sum(dim=1) if reduction == "sum" else squared.mean(dim=1)).mean()
                torch.testing.assert_close(got[k], expected)


@pytest.mark.parametrize("name", ["det_nn", "det_ensemble"])
def test_he_normal_is_keras_truncated_normal(name):
    """init 'he_normal': hidden weights N(0, σ²) truncated at ±2σ, σ = √(2 / fan_in) / 0.8796…, so their std is
    √(2 / fan_in); the output layer keeps Keras' Glorot uniform (the authors' Dense(D) set no initialiser);
    zero biases; every member its own draw, reproducible from the seed's generator."""
    members = 2 if name == "det_ensemble" else 1
    config = ModelConfig(name, hidden=(400, 300), members=members, init="he_normal")

    def build(seed):
        return model_class(name)(in_dim=500, out_dim=3, config=config, generators=[torch.Generator().manual_seed(seed)], dtype=F64)

    model = build(0)
    for layer, fan_in in ((0, 500), (1, 400)):
        w = model.weights[layer].detach()
        sigma = math.sqrt(2 / fan_in) / HE_NORMAL_STD_CORRECTION
        for e in range(members):
            member = w[e]
            assert member.abs().max() <= 2 * sigma and member.abs().max() > 1.99 * sigma  # cut at 2σ, and reaching it
            assert abs(member.mean()) < 0.01 * sigma
            assert member.std().item() == pytest.approx(math.sqrt(2 / fan_in), rel=0.01)
            # The shape of a normal truncated at ±2: P(|z| > 1 | |z| ≤ 2) = (0.9545 − 0.6827) / 0.9545 = 0.2847.
            assert (member.abs() > sigma).double().mean().item() == pytest.approx(0.2847, abs=0.005)
    limit = math.sqrt(6 / (300 + 3))
    out = model.weights[2].detach()
    assert out.abs().max() <= limit and out.std().item() == pytest.approx(limit / math.sqrt(3), rel=0.1)
    assert all(not b.any() for b in model.biases)
    if members > 1:
        assert not torch.equal(model.weights[0][0], model.weights[0][1])
    assert all(torch.equal(a, b) for a, b in zip(model.parameters(), build(0).parameters()))
    assert not torch.equal(model.weights[0], build(1).weights[0])


def test_no_output_bias_stays_zero_and_untrained():
    """output_bias False: the output layer's bias is a constant zero outside `parameters()`; fitting leaves it."""
    config = ModelConfig("det_ensemble", hidden=(8,), members=2, output_bias=False, train=TrainConfig(max_epochs=3))
    model = model_class("det_ensemble")(in_dim=1, out_dim=1, config=config, generators=[torch.Generator()], dtype=F64)
    assert len(model.parameters()) == 3 and all(p is not model.biases[-1] for p in model.parameters())
    model.fit(*sin_data(50))
    assert not model.biases[-1].any() and not model.biases[-1].requires_grad
    assert model.biases[0].any()  # the hidden bias did train


@pytest.mark.parametrize("settings", [("rows", None, 50), ("capacity", CAPACITY, CAPACITY)])
def test_concrete_dropout_regulariser_by_hand(settings):
    """Σ over dropout layers of l²/N · ‖W‖² / (1 − p) + 2/N · fan_in · (p log p + (1 − p) log(1 − p)), with N the
    fit's rows (50 here) or, under regularizer_n 'capacity', the buffer's capacity 2000."""
    regularizer_n, capacity, n = settings
    config = ModelConfig("concrete_dropout", hidden=(6, 4), regularizer_n=regularizer_n)
    model = model_class("concrete_dropout")(in_dim=3, out_dim=2, config=config, capacity=capacity,
                                            generators=[torch.Generator().manual_seed(s) for s in (0, 1)], dtype=F64)
    _perturbed(model)
    model.n_data = 50
    with torch.no_grad():
        got = model.regularizer()
    for s in range(2):
        assert math.isclose(got[s].item(), _dropout_regulariser_by_hand(model, s, n), rel_tol=1e-12)


def _dropout_regulariser_by_hand(model, s, n):
    expected = 0.0
    for layer, w in enumerate(model.weights):  # hidden layers, mean head, log-variance head
        p = torch.sigmoid(model.p_logit[s, layer]).item()
        fan_in = w.shape[1]
        expected += 1e-8 / n * (w[s] ** 2).sum().item() / (1 - p)
        expected += 2 / n * fan_in * (p * math.log(p) + (1 - p) * math.log(1 - p))
    return expected


@pytest.mark.parametrize("reduction", ["sum", "mean"])
def test_concrete_dropout_loss_by_hand(reduction):
    """The objective: Σ (or, under loss_reduction 'mean', the mean) over outputs of exp(−log σ²)(y − μ)² + log σ²,
    averaged over rows, plus the regulariser with N = the capacity 2000; the masks are the forward pass's."""
    config = ModelConfig("concrete_dropout", hidden=(6, 4), regularizer_n="capacity", loss_reduction=reduction)
    model = model_class("concrete_dropout")(in_dim=3, out_dim=2, config=config, capacity=CAPACITY,
                                            generators=[torch.Generator().manual_seed(s) for s in (0, 1)], dtype=F64)
    _perturbed(model)
    model.n_data = 50
    g = torch.Generator().manual_seed(5)
    x, y = torch.randn(2, 9, 3, generator=g, dtype=F64), torch.randn(2, 9, 2, generator=g, dtype=F64)
    states = [gen.get_state() for gen in model.generators]
    with torch.no_grad():
        got = model.objective(x, y, torch.ones(2, dtype=torch.bool))
    for gen, state in zip(model.generators, states):
        gen.set_state(state)
    mean, log_var = model.forward(x, [True, True], variance=True)
    for s in range(2):
        terms = torch.exp(-log_var[s]) * (y[s] - mean[s]) ** 2 + log_var[s]
        nll = (terms.sum(dim=1) if reduction == "sum" else terms.mean(dim=1)).mean().item()
        assert math.isclose(got[s].item(), nll + _dropout_regulariser_by_hand(model, s, CAPACITY), rel_tol=1e-12)


def _dropout_prediction_by_loop(model, x, seed_generators):
    """The per-row MC prediction from the formula in concrete_dropout's docstring, row by row: each of the T·B
    rows (pass-major) draws its own u ~ U(0, 1) per unit and layer, layer after layer (hidden layers, mean head,
    log-variance head), from its seed's generator. Returns each pass's means and log-variances `(S × T × B × out)`."""
    t, (n_seeds, b, _) = model.config.mc_samples, x.shape
    means, log_vars = torch.empty(n_seeds, t * b, model.out_dim, dtype=F64), torch.empty(n_seeds, t * b, model.out_dim, dtype=F64)
    n_hidden = len(model.config.hidden)
    for s, g in enumerate(seed_generators):
        widths = [w.shape[1] for w in model.weights]
        noise = [torch.rand(t * b, width, generator=g, dtype=F64) for width in widths]
        p = torch.sigmoid(model.p_logit[s].detach())
        for r in range(t * b):
            def dense(h, layer):
                logit_p = math.log(p[layer] + 1e-7) - math.log(1 - p[layer] + 1e-7)
                keep = 1 - torch.sigmoid((logit_p + torch.logit(noise[layer][r], eps=1e-7)) / 0.1)
                return (h * keep / (1 - p[layer])) @ model.weights[layer][s].detach() + model.biases[layer][s, 0].detach()
            h = x[s, r % b]
            for layer in range(n_hidden):
                h = torch.relu(dense(h, layer))
            means[s, r], log_vars[s, r] = dense(h, n_hidden), dense(h, n_hidden + 1)
    return means.view(n_seeds, t, b, -1), log_vars.view(n_seeds, t, b, -1)


def test_per_row_masks_at_prediction():
    """dropout_masks 'per_row' (as Keras' predict): identical queries in one call get different samples within a
    pass (under 'per_pass' they get the same), and the prediction equals a row-by-row loop over the formula."""
    settings = dict(hidden=(8, 8), mc_samples=4)
    models = {}
    for masks in ("per_row", "per_pass"):
        config = ModelConfig("concrete_dropout", dropout_masks=masks, **settings)
        models[masks] = _perturbed(model_class("concrete_dropout")(
            in_dim=3, out_dim=2, config=config, generators=[torch.Generator().manual_seed(s) for s in (0, 1)], dtype=F64))
    same = torch.randn(2, 1, 3, generator=torch.Generator().manual_seed(2), dtype=F64).expand(-1, 5, -1)
    model = models["per_row"]
    states = [g.get_state() for g in model.generators]
    prediction = model.predict(same)
    assert not torch.equal(prediction.mean[:, 0], prediction.mean[:, 1])
    shared = models["per_pass"].predict(same)
    # The same to rounding: rows of one product may go through different micro-kernels (under MKL_CBWR=AVX2 here).
    torch.testing.assert_close(shared.mean, shared.mean[:, :1].expand_as(shared.mean), rtol=1e-13, atol=1e-15)
    replay = []
    for state in states:
        g = torch.Generator().manual_seed(0)
        g.set_state(state)
        replay.append(g)
    means, log_vars = _dropout_prediction_by_loop(model, same, replay)
    assert not torch.equal(means[:, 0, 0], means[:, 0, 1])  # within pass 0, two copies of the query differ
    torch.testing.assert_close(prediction.mean, means.mean(dim=1), rtol=0, atol=1e-12)
    torch.testing.assert_close(prediction.epistemic, means.var(dim=1, correction=0), rtol=0, atol=1e-12)
    torch.testing.assert_close(prediction.aleatoric, log_vars.exp().mean(dim=1), rtol=0, atol=1e-12)
    for g, ref in zip(model.generators, replay):
        assert torch.equal(g.get_state(), ref.get_state())  # the loop drew exactly what the prediction drew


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


@pytest.mark.parametrize("name", ["det_nn", "det_ensemble", "anchored_ensemble", "prob_ensemble"])
@pytest.mark.parametrize("standardize", [False, True])
def test_the_planners_imagine_predicts_what_predict_does(name, standardize):
    """The planner's feature-major `imagine` (one product per layer, biases inside, the member mean in the last
    layer) against the obvious reference, H calls of `predict`: equal to rounding in float64, on three hidden
    layers of different widths and members that differ; the same best sequence is chosen."""
    from mbrl_mujoco.planning.base import score

    task = get_task("pendulum")
    config = ModelConfig(name, hidden=(16, 8, 12), members=3, standardize=standardize,
                         train=TrainConfig(max_epochs=3))
    generators = [torch.Generator().manual_seed(seed) for seed in (0, 1)]
    model = model_class(name).for_task(task, config=config, generators=generators, dtype=F64)
    x = torch.randn(2, 64, 4, dtype=F64, generator=torch.Generator().manual_seed(5)) * 2
    model.fit(x, 0.3 * torch.sin(x[..., :3]) + 0.1)
    obs = torch.tensor([[1.0, 0.0, 0.5], [0.0, -1.0, -2.0]], dtype=F64)
    actions = torch.rand(2, 200, 15, 1, dtype=F64, generator=torch.Generator().manual_seed(6)) * 4 - 2
    fast, slow = model.imagine(obs, actions), DynamicsModel.imagine(model, obs, actions)
    assert fast.shape == (2, 200, 15, 3) and fast.dtype == F64
    torch.testing.assert_close(fast, slow, rtol=1e-12, atol=1e-12)
    assert torch.equal(score(task, obs, actions, fast).argmax(1), score(task, obs, actions, slow).argmax(1))
    # The layers are kept between calls, and made again when the weights or the scalers change.
    model.fit(x, 0.5 * torch.cos(x[..., :3]) - 0.2)
    with torch.no_grad():
        model.parameters()[0].mul_(1.5)  # in place, as an optimiser step
    torch.testing.assert_close(model.imagine(obs, actions), DynamicsModel.imagine(model, obs, actions),
                               rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="NaN or infinite"):
        model.imagine(obs, actions.clone().index_fill_(1, torch.tensor([7]), float("nan")))
    with pytest.raises(ValueError, match="shape"):
        model.imagine(obs[:, :2], actions)



@pytest.mark.parametrize("bad", [[float("nan")], [float("inf")], [-float("inf")], [float("inf"), -float("inf")]])
def test_check_finite_finds_bad_values_and_passes_finite_values_whose_sum_overflows(bad):
    huge = torch.full((4, 5), 3e38, dtype=torch.float32)  # finite, but their float32 sum is infinite
    check_finite("huge", huge)
    check_finite("empty", torch.empty(0, 3))
    huge.view(-1)[[3, 11][:len(bad)]] = torch.tensor(bad)
    for array in (huge, torch.tensor([1.0, *bad])):
        with pytest.raises(ValueError, match="queries contains NaN or infinite values"):
            check_finite("queries", array)
