"""PETS's probabilistic ensemble: its noise model on a heteroscedastic toy, epistemic variance away from the data, the
learnt log-variance bounds, the loss and the prediction against member-by-member formulas, seed independence, warm
start, TS-∞ against each member's own rollout, information-gain exploration, and bad input."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from mbrl_mujoco.config import ModelConfig, TrainConfig
from mbrl_mujoco.profiles import resolve_config
from mbrl_mujoco.models import model_class
from mbrl_mujoco.planning.exploration import information_gain
from test_models_nn import _perturbed as perturbed

F64 = torch.float64
NAME = "prob_ensemble"
KERAS_TRAIN = dict(val_split="newest", keep_optimizer=True, restore_best="early_stop", member_order="own")
"""The profiles' training for this model (the authors' Keras procedure, as every model gets)."""


def make(*, in_dim=1, out_dim=1, seeds=(1,), hidden=(16, 16), members=5, train=None, **options):
    config = ModelConfig(NAME, hidden=hidden, members=members, train=train or TrainConfig(), **options)
    generators = [torch.Generator().manual_seed(s) for s in seeds]
    return model_class(NAME)(in_dim=in_dim, out_dim=out_dim, config=config, generators=generators, dtype=F64)


def noise_std(x: torch.Tensor) -> torch.Tensor:
    """Noise std 0.02 at x = −1 growing linearly to 0.32 at x = 1 (as concrete dropout's test)."""
    return 0.02 + 0.15 * (x + 1)


def toy(n: int, *, seeds: int = 1, seed: int = 0, noise=noise_std) -> tuple[torch.Tensor, torch.Tensor]:
    """`(seeds × n × 1)` inputs uniform on [−1, 1], targets sin(3x) + noise(x)·ε, different for every seed, float64."""
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(seeds, n, 1, generator=g, dtype=F64) * 2 - 1
    return x, torch.sin(3 * x) + noise(x) * torch.randn(seeds, n, 1, generator=g, dtype=F64)


@pytest.fixture(scope="module")
def heteroscedastic():
    """E = 5 members fitted on 1000 heteroscedastic points (40 epochs, about 1.3k steps)."""
    model = make(hidden=(32, 32), train=TrainConfig(max_epochs=40, patience=40, lr=3e-3))
    report = model.fit(*toy(1000))
    assert (report.epochs == 40).all()
    return model


# --- what it learns ---------------------------------------------------------------------------------------------


def test_aleatoric_variance_tracks_the_noise_variance(heteroscedastic):
    """From x = −0.6 to 0.9 the true noise variance grows 14× (0.0065 to 0.093); the predicted aleatoric variance
    follows it within ±35 % everywhere there. (Closer to x = −1, where the true log-variance, −7.8 at −1, nears
    the learnt lower bound, about −7.3 after this fit, the soft bound lifts the prediction: 2.8× at x = −0.9.)"""
    x = torch.tensor([-0.6, -0.3, 0.0, 0.3, 0.6, 0.9], dtype=F64).view(1, -1, 1)
    prediction = heteroscedastic.predict(x)
    ratio = (prediction.aleatoric / noise_std(x).square()).flatten()
    assert ((ratio > 0.65) & (ratio < 1.35)).all(), ratio
    error = (prediction.mean - torch.sin(3 * x)).abs().flatten()
    assert (error < 0.5 * noise_std(x).flatten()).all()


def test_epistemic_variance_grows_away_from_the_data(heteroscedastic):
    inside = heteroscedastic.predict(torch.linspace(-1, 1, 101, dtype=F64).view(1, -1, 1)).epistemic.mean()
    far = heteroscedastic.predict(torch.full((1, 1, 1), 3.0, dtype=F64)).epistemic.mean()
    assert far >= 20 * inside > 0


def test_log_variance_stays_within_the_learnt_bounds(heteroscedastic):
    """The bounds are trained (they left +0.5 / −10 and stay ordered), and log σ² lies in [min, max + softplus(min −
    max)] for every member: for raw head outputs from −1000 to 1000, rising with them, and for queries far outside
    the data."""
    model = heteroscedastic
    upper, lower = model.max_logvar.detach(), model.min_logvar.detach()
    assert (upper != 0.5).all() and (lower != -10.0).all() and (lower < upper).all()
    ceiling = upper + torch.nn.functional.softplus(lower - upper)
    raw = torch.linspace(-1e3, 1e3, 2001, dtype=F64).view(1, -1, 1).expand(model.members, -1, -1)
    with torch.no_grad():
        squashed = model.bounded(raw)
    assert (squashed >= lower).all() and (squashed <= ceiling + 1e-12).all()
    assert (squashed.diff(dim=1) >= 0).all()
    torch.testing.assert_close(squashed[:, :1], lower, rtol=0, atol=1e-12)  # flat at the bounds far out
    torch.testing.assert_close(squashed[:, -1:], ceiling, rtol=0, atol=1e-12)
    x = torch.tensor([-1e3, -30.0, -1.0, 0.0, 1.0, 30.0, 1e3], dtype=F64).view(1, -1, 1)
    with torch.no_grad():
        log_var = model.bounded(model.heads_of(x)[1])
    assert (log_var >= lower).all() and (log_var <= ceiling + 1e-12).all()
    _, variances = model.member_predictions(x, variance=True)
    torch.testing.assert_close(variances.mean(dim=1), model.predict(x).aleatoric)


# --- against the formulas, member by member ---------------------------------------------------------------------


def _perturbed(model, seed=3):
    """`model` with every trainable tensor moved by N(0, 0.3²), bounds included, so that no term is trivial."""
    return perturbed(model, seed, scale=0.3)


def _member_by_hand(model, k, x):
    """Member k's mean and bounded log-variance `(b × out)` for its rows `x (b × in)`: plain matrix products, then
    the two softplus steps of the module docstring, written with log1p(exp(·))."""
    h = x
    for layer, (w, b) in enumerate(zip(model.weights, model.biases)):
        h = h @ w[k] + b[k]
        h = torch.relu(h) if layer < len(model.weights) - 1 else h
    mean, raw = h[:, : model.out_dim], h[:, model.out_dim :]
    top, bottom = model.max_logvar[k, 0], model.min_logvar[k, 0]
    upper = top - torch.log1p(torch.exp(top - raw))
    return mean, bottom + torch.log1p(torch.exp(upper - bottom))


def test_objective_and_prediction_equal_member_by_member_formulas():
    """The batched S·E pass equals a loop over members: the loss mean over rows and outputs of exp(−log σ²)(y − μ)²
    + log σ², plus 0.01 (Σ max − Σ min), for rows shared by a seed's members and for rows of each member's own;
    the prediction's mean, population variance of the means, and mean of the variances."""
    s, e, in_dim, out_dim = 2, 3, 3, 2
    model = _perturbed(make(in_dim=in_dim, out_dim=out_dim, seeds=(0, 1), hidden=(7, 5), members=e))
    g = torch.Generator().manual_seed(1)
    shared = torch.randn(s, 9, in_dim, generator=g, dtype=F64), torch.randn(s, 9, out_dim, generator=g, dtype=F64)
    own = torch.randn(s * e, 9, in_dim, generator=g, dtype=F64), torch.randn(s * e, 9, out_dim, generator=g, dtype=F64)
    with torch.no_grad():
        for (x, y), per_member in ((shared, False), (own, True)):
            got = model.objective(x, y, torch.ones(s, dtype=torch.bool))
            for k in range(s * e):
                row = k if per_member else k // e
                mean, log_var = _member_by_hand(model, k, x[row])
                nll = (torch.exp(-log_var) * (y[row] - mean) ** 2 + log_var).mean()
                penalty = 0.01 * (model.max_logvar[k].sum() - model.min_logvar[k].sum())
                assert math.isclose(got[k].item(), (nll + penalty).item(), rel_tol=1e-12)
        queries = torch.randn(s, 6, in_dim, generator=g, dtype=F64)
        prediction = model.predict(queries)
        for seed in range(s):
            means, variances = zip(*(_member_by_hand(model, seed * e + m, queries[seed]) for m in range(e)))
            means, variances = torch.stack(means), torch.stack(variances).exp()
            torch.testing.assert_close(prediction.mean[seed], means.mean(dim=0), rtol=0, atol=1e-12)
            torch.testing.assert_close(prediction.epistemic[seed], means.var(dim=0, correction=0), rtol=0, atol=1e-12)
            torch.testing.assert_close(prediction.aleatoric[seed], variances.mean(dim=0), rtol=0, atol=1e-12)
    assert len(model.parameters()) == 2 * 3 + 2
    assert all(p.shape[0] == s * e and p.requires_grad for p in model.parameters())


def test_lean_path_gives_the_same_mean(heteroscedastic):
    x = torch.linspace(-1, 1, 11, dtype=F64).view(1, -1, 1)
    lean, full = heteroscedastic.predict(x, variance=False), heteroscedastic.predict(x)
    assert lean.epistemic is None and lean.aleatoric is None
    torch.testing.assert_close(lean.mean, full.mean, rtol=0, atol=0)


# --- seeds, warm start ------------------------------------------------------------------------------------------


def test_seed_alone_equals_seed_among_five():
    """Seed 3 trained and queried alone gives what it gives as one of seeds 0…4 (float64, the profiles' Keras
    training with a kept optimiser, over two fits), TS-∞ member draws included."""
    data = [toy(60, seeds=5, seed=7), toy(90, seeds=5, seed=8)]
    settings = dict(hidden=(12, 12), train=TrainConfig(max_epochs=12, patience=3, lr=1e-2, **KERAS_TRAIN),
                    pe_propagation="ts_inf")
    together, alone = make(seeds=(0, 1, 2, 3, 4), **settings), make(seeds=(3,), **settings)
    for x, y in data:
        report_all, report_one = together.fit(x, y), alone.fit(x[3:4], y[3:4])
        assert (report_all.epochs[3] == report_one.epochs[0]).all()
        torch.testing.assert_close(torch.as_tensor(report_all.val_loss[3]), torch.as_tensor(report_one.val_loss[0]),
                                   rtol=1e-9, atol=0)
    e = alone.members
    for p_all, p_one in zip(together.parameters(), alone.parameters()):
        torch.testing.assert_close(p_all[3 * e : 4 * e], p_one, rtol=0, atol=1e-9)
    queries = torch.linspace(-2, 2, 9, dtype=F64).view(1, -1, 1)
    for v_all, v_one in zip(together.predict(queries.expand(5, -1, -1)), alone.predict(queries)):
        torch.testing.assert_close(v_all[3:4], v_one, rtol=0, atol=1e-9)
    # TS-∞ through `imagine` (1-D "observation" with no action dimension: in_dim = out_dim = 1).
    obs, actions = torch.zeros(5, 1, dtype=F64), torch.zeros(5, 7, 4, 0, dtype=F64)
    torch.testing.assert_close(together.imagine(obs, actions)[3:4], alone.imagine(obs[3:4], actions[3:4]),
                               rtol=0, atol=1e-9)


def test_warm_start_continues_from_the_last_fit():
    """A second fit starts where the first ended, bounds included: a short, slow second fit stays near the first
    fit's parameters and keeps its low loss, which a fresh ensemble does not reach in one epoch."""
    x, y = toy(200)
    model = make(train=TrainConfig(max_epochs=40, patience=40, lr=3e-3))
    first = model.fit(x, y)
    after_first = [p.detach().clone() for p in model.parameters()]
    assert not torch.equal(after_first[-2], torch.full_like(after_first[-2], 0.5))  # the bounds trained
    fresh_loss = make(train=TrainConfig(max_epochs=1, patience=1, lr=3e-3)).fit(x, y).train_loss.mean()
    model.config = dataclasses.replace(model.config, train=TrainConfig(max_epochs=1, lr=1e-5))
    second = model.fit(x, y)
    assert second.train_loss.mean() < first.train_loss.mean() + 0.2 < fresh_loss
    moved = sum(float((p.detach() - q).square().sum()) for p, q in zip(model.parameters(), after_first))
    assert 0 < moved < 1e-4 * sum(float(q.square().sum()) for q in after_first)


# --- planning and exploration -----------------------------------------------------------------------------------


def _pendulum_like(**options):
    """S = 2 seeds, observation 3 + action 1, fitted briefly on random data (float64)."""
    model = make(in_dim=4, out_dim=3, seeds=(0, 1), members=4, train=TrainConfig(max_epochs=3), **options)
    g = torch.Generator().manual_seed(0)
    model.fit(torch.randn(2, 64, 4, generator=g, dtype=F64), 0.1 * torch.randn(2, 64, 3, generator=g, dtype=F64))
    obs, actions = torch.randn(2, 3, generator=g, dtype=F64), torch.rand(2, 12, 6, 1, generator=g, dtype=F64) * 4 - 2
    return model, obs, actions


def test_ts_inf_follows_one_member_per_sequence():
    """Under 'ts_inf' sequence n of seed s is member k's own mean rollout for the whole horizon, with k drawn per
    sequence from the seed's generator; the default 'mean' rolls out the ensemble mean (the base class's imagine)."""
    model, obs, actions = _pendulum_like(pe_propagation="ts_inf")
    states = [g.get_state() for g in model.generators]
    predicted = model.imagine(obs, actions)
    for g, state in zip(model.generators, states):
        g.set_state(state)
    members = model.draw_members(actions.shape[1])
    assert len(set(members.flatten().tolist())) > 1  # the draw does pick different members
    for s in range(2):
        for n in range(actions.shape[1]):
            state = obs.clone()
            for t in range(actions.shape[2]):
                means = model.member_predictions(torch.cat([state, actions[:, n, t]], dim=-1)[:, None])
                state = state + means[:, members[s, n], 0]
                torch.testing.assert_close(predicted[s, n, t], state[s], rtol=0, atol=1e-12)
    mean_model = dataclasses.replace(model.config, pe_propagation="mean")
    model.config = mean_model
    by_mean = model.imagine(obs, actions)
    first = obs[:, None] + model.predict(torch.cat([obs[:, None].expand(-1, 12, -1), actions[:, :, 0]], -1)).mean
    torch.testing.assert_close(by_mean[:, :, 0], first, rtol=0, atol=1e-12)
    assert not torch.allclose(by_mean, predicted)


def test_ts_inf_in_the_loop_keeps_seeds_independent():
    """TS-∞ draws each plan's members from the seeds' model streams: seed 3 alone still runs as seed 3 of 0…4."""
    from mbrl_mujoco.loop import run_cell

    settings = {"dtype": "float64", "planner.epsilon": "0.3", "planner.n_sequences": "20", "planner.horizon": "4",
                "model.pe_propagation": "ts_inf"}

    def cell(seeds):
        return run_cell(resolve_config("reacher", NAME, profile="quick", seeds=seeds, episodes=3, device="cpu",
                                       overrides=settings))

    alone, beside = cell((3,)), cell((0, 1, 2, 3, 4))
    torch.testing.assert_close(torch.as_tensor(alone.returns[:, 0]), torch.as_tensor(beside.returns[:, 3]),
                               rtol=0, atol=1e-6)


def test_information_gain_explores_where_the_members_disagree(heteroscedastic):
    """Information-gain exploration reads Prediction.epistemic: of candidate actions inside and far outside the
    data, it takes the far one (a 1-D model read as observation 0-D + action 1-D)."""
    candidates = torch.tensor([[[-0.5], [0.0], [0.5], [4.0]]], dtype=F64)
    chosen = information_gain(heteroscedastic, torch.zeros(1, 0, dtype=F64), candidates)
    assert chosen.flatten().tolist() == [4.0]


# --- bad input --------------------------------------------------------------------------------------------------


def test_bad_input_is_refused_with_a_clear_error():
    with pytest.raises(ValueError, match="unknown model.pe_propagation 'ts1'; valid values: mean, ts_inf"):
        make(pe_propagation="ts1")
    with pytest.raises(ValueError, match=r"needs config.members ≥ 2"):
        make(members=1)
    with pytest.raises(ValueError, match="hidden layer widths"):
        make(hidden=())
    model, obs, actions = _pendulum_like(pe_propagation="ts_inf")
    with pytest.raises(ValueError, match=r"imagine needs obs \(S=2 × 3\) and actions \(S × N × H × 1\)"):
        model.imagine(obs, actions[..., :0])
    with pytest.raises(ValueError, match=r"queries must have shape \(S=2 × B × 4\)"):
        model.member_predictions(torch.zeros(2, 5, 3, dtype=F64))
    with pytest.raises(ValueError, match="queries contains NaN"):
        model.predict(torch.full((2, 1, 4), math.nan, dtype=F64))
    with pytest.raises(ValueError, match="unknown model.pe_propagation 'sample'; valid values: mean, ts_inf"):
        resolve_config("pendulum", NAME, profile="quick", seeds=(0,), device="cpu",
                       overrides={"model.pe_propagation": "sample"})
    with pytest.raises(ValueError, match="det_ensemble does not use the setting model.pe_propagation"):
        resolve_config("pendulum", "det_ensemble", profile="quick", seeds=(0,), device="cpu",
                       overrides={"model.pe_propagation": "ts_inf"})


def test_profiles_give_it_the_deterministic_ensembles_networks():
    """The paper has no probabilistic ensemble (nor have its authors' code): the paper profile gives it the
    deterministic ensemble's Table 4 widths and E = 5, the quick profile the quick widths and members; both train
    it as the authors' Keras code trained the ensembles."""
    for env in ("pendulum", "hopper"):
        for profile in ("paper", "quick"):
            pe = resolve_config(env, NAME, profile=profile, seeds=(0,), device="cpu").model
            de = resolve_config(env, "det_ensemble", profile=profile, seeds=(0,), device="cpu").model
            assert pe.hidden == de.hidden and pe.members == de.members and pe.train == de.train
            assert pe.pe_propagation == "mean" and not pe.standardize
    assert resolve_config("hopper", NAME, profile="paper", seeds=(0,), device="cpu").model.hidden == (250, 250, 250)
