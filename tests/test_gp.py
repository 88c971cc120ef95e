"""The exact GP model: fits a toy, knows where it has no data, equals slow references, batched equals separate;
both kernel layouts (one shared kernel per seed, one per output) and both faithful normalisations."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
import torch

from mbrl_mujoco.config import ModelConfig
from mbrl_mujoco.models import ModelDiverged, model_class
from mbrl_mujoco.models import gp as gp_module
from mbrl_mujoco.models.gp import FAITHFUL_NOISE, GaussianProcess

F64 = torch.float64
TOY_NOISE_STD = 0.1


KERNELS = ("shared", "per_output")


def make_gp(mode="faithful", seeds=(0,), *, in_dim=1, out_dim=1, iters=50, dtype=F64, kernel="per_output",
            normalize="max_abs", **kwargs):
    config = ModelConfig(name="gp", gp_mode=mode, gp_fit_iters=iters, gp_kernel=kernel, gp_normalize=normalize)
    generators = [torch.Generator().manual_seed(s) for s in seeds]
    return GaussianProcess(in_dim=in_dim, out_dim=out_dim, config=config, generators=generators, dtype=dtype, **kwargs)


def toy(n=200, seed=0):
    """Noisy sin(3x) on x ∈ [−1, 1], shaped (1 × n × 1)."""
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(1, n, 1, generator=g, dtype=F64) * 2 - 1
    return x, torch.sin(3 * x) + TOY_NOISE_STD * torch.randn(x.shape, generator=g, dtype=F64)


def random_data(seeds, n, in_dim, out_dim, seed=1):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(len(seeds), n, in_dim, generator=g, dtype=F64)
    y = torch.sin(x @ torch.randn(in_dim, out_dim, generator=g, dtype=F64)) + 0.05 * torch.randn(
        len(seeds), n, out_dim, generator=g, dtype=F64
    )
    return x, y


GRID = torch.linspace(-1, 1, 101, dtype=F64).view(1, -1, 1)


def test_registered_as_gp():
    assert model_class("gp") is GaussianProcess


@pytest.fixture(scope="module")
def fitted_toy():
    """The fitted GP after one fit (50 Adam steps, the default) on the toy, with its FitReport."""
    x, y = toy()
    model = make_gp("fitted", iters=50)
    return model, model.fit(x, y)


@pytest.mark.parametrize("mode, seed", [("faithful", 1), ("faithful", 2), ("fitted", 0)])
def test_fits_toy_and_is_uncertain_away_from_data(mode, seed, fitted_toy):
    if mode == "fitted":
        model = fitted_toy[0]
    else:
        model = make_gp(mode, (seed,))
        model.fit(*toy())
    pred = model.predict(GRID)
    mse = float((pred.mean - torch.sin(3 * GRID)).square().mean())
    # Bound: the noise variance σ² = 0.01, the error of merely repeating the noisy observations (predicting zero
    # scores 0.5). Faithful seeds 1 and 2 draw ℓ = 0.94 and 0.08; seed 0 draws ℓ = 0.03, only three data spacings,
    # and interpolates the noise (MSE ≈ 2.8σ²): the faithful setting's random lengthscales are its weakness.
    assert mse < TOY_NOISE_STD**2, f"MSE {mse:.4f}, lengthscale {model.lengthscale.flatten().tolist()}"
    far = model.predict(torch.full((1, 1, 1), 3.0, dtype=F64)).epistemic
    inside = pred.epistemic.mean()
    assert far.item() >= 5 * inside.item(), f"variance at x = 3: {far.item():.3g}, inside: {inside.item():.3g}"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_faithful_passes_close_to_training_points(seed):
    # On noise-free targets the faithful GP's residual at its training points is set by its noise variance, 1e-3
    # in units of max |y|: it must lie below √1e-3 · max|y|. (On noisy data a long drawn lengthscale smooths the
    # noise instead, as a GP should.)
    x, _ = toy()
    y = torch.sin(3 * x)
    model = make_gp("faithful", (seed,))
    model.fit(x, y)
    residual = (model.predict(x, variance=False).mean - y).square().mean().sqrt()
    level = math.sqrt(FAITHFUL_NOISE) * y.abs().max()
    assert residual < level, f"RMS residual {residual:.4g}, noise level {level:.4g}, ℓ = {model.lengthscale.item():.3g}"


def test_faithful_hyperparameters_drawn_once_per_seed():
    a, b = make_gp(seeds=(0, 1), in_dim=3, out_dim=2), make_gp(seeds=(0, 1), in_dim=3, out_dim=2)
    assert torch.equal(a.lengthscale, b.lengthscale)  # the seed's generator decides
    assert not torch.equal(a.lengthscale[0], a.lengthscale[1])  # per seed ...
    assert a.lengthscale.shape == (2, 2, 3)  # ... per output and input dimension
    assert ((a.lengthscale > 0) & (a.lengthscale <= 1)).all()
    before = a.lengthscale.clone()
    x, y = random_data((0, 1), 40, 3, 2)
    a.fit(x, y)
    a.fit(x[:, :20], y[:, :20])
    assert torch.equal(a.lengthscale, before)  # never fitted: kept across episodes
    assert torch.allclose(a.noise_variance, torch.full((2, 2), FAITHFUL_NOISE, dtype=F64))
    assert torch.equal(a.signal_variance, torch.ones(2, 2, dtype=F64))


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("normalize", ["max_abs", "mean_std"])
def test_faithful_normalisation_is_one_scalar(kernel, normalize):
    # Targets × 10 (inputs unchanged): the normalised problem is the same, so the mean scales by 10, variances by 100.
    x, y = random_data((0,), 60, 2, 2)
    q = torch.randn(1, 7, 2, dtype=F64)
    a, b = (make_gp(in_dim=2, out_dim=2, kernel=kernel, normalize=normalize) for _ in range(2))
    a.fit(x, y)
    b.fit(x, 10 * y)
    pa, pb = a.predict(q), b.predict(q)
    torch.testing.assert_close(pb.mean, 10 * pa.mean)
    torch.testing.assert_close(pb.epistemic, 100 * pa.epistemic)
    # One scalar for all target dimensions: the noise in data units is 1e-3 · scale² for every output.
    scale = float(y.abs().max()) if normalize == "max_abs" else float(y.std(correction=0))
    torch.testing.assert_close(pa.aleatoric, torch.full_like(pa.aleatoric, FAITHFUL_NOISE * scale**2))


def test_fitted_learns_noise_variance_and_warm_starts(fitted_toy):
    model, first = fitted_toy
    noise = model.predict(GRID[:, :1]).aleatoric.item()
    # The ML estimate from 200 points has a relative spread of about √(2/200) = 10 %; allow ±40 %.
    assert 0.6 * TOY_NOISE_STD**2 < noise < 1.4 * TOY_NOISE_STD**2, f"learnt noise variance {noise:.4g}"
    assert first.epochs[0] == 50
    start = model.log_lengthscale.clone()
    second = model.fit(*toy())  # warm start: continues from the first fit's optimum, not from the initial values
    assert second.train_loss[0] <= first.train_loss[0] + 1e-3
    assert (model.log_lengthscale - start).abs().max() < 0.2


@pytest.mark.parametrize("columns", [1, 3])
def test_analytic_marginal_likelihood_gradient_equals_autograd(columns):
    # columns > 1: a shared kernel's likelihood, the sum over independent outputs of each one's.
    g = torch.Generator().manual_seed(3)
    n_gp, m, d = 3, 30, 4
    x = torch.randn(n_gp, m, d, generator=g, dtype=F64)
    y = torch.randn(n_gp, m, columns, generator=g, dtype=F64)
    params = [torch.randn(n_gp, d, generator=g, dtype=F64) * 0.3, torch.randn(n_gp, generator=g, dtype=F64) * 0.3,
              torch.randn(n_gp, generator=g, dtype=F64) - 3]
    nll, grads = gp_module._nll_and_grad(x, y, *params)

    leaves = [p.clone().requires_grad_(True) for p in params]
    log_ls, log_sf, log_sn = leaves
    r = math.sqrt(5) * torch.cdist(x / log_ls.exp()[:, None], x / log_ls.exp()[:, None])
    k = log_sf.exp()[:, None, None] * (1 + r + r**2 / 3) * torch.exp(-r)
    k = k + (gp_module.NOISE_FLOOR + log_sn.exp())[:, None, None] * torch.eye(m, dtype=F64)
    mvn = torch.distributions.MultivariateNormal(torch.zeros(m, dtype=F64), k)
    reference = -mvn.log_prob(y.permute(2, 0, 1)).sum(0) / m  # (R × G × M) against G kernels, summed over R
    reference.sum().backward()
    torch.testing.assert_close(nll, reference.detach(), rtol=1e-9, atol=1e-9)
    for got, leaf in zip(grads, leaves):
        torch.testing.assert_close(got, leaf.grad, rtol=1e-6, atol=1e-9)


def _reference_posterior(model, x, y, q, x_shift, x_scale, y_shift, y_scale):
    """The obvious GP equations per seed and output: full kernel from cdist, torch.linalg.solve on K + σ_n²I."""
    means, variances = [], []
    for s in range(x.shape[0]):
        m_s, v_s = [], []
        for o in range(y.shape[2]):
            k_o = o if model.n_kernels > 1 else 0  # a shared kernel serves every output
            ls, sf, sn = model.lengthscale[s, k_o], model.signal_variance[s, k_o], model.noise_variance[s, k_o]
            a, b = (x[s] - x_shift[s]) / x_scale[s] / ls, (q[s] - x_shift[s]) / x_scale[s] / ls

            def kern(u, v):
                r = math.sqrt(5) * torch.cdist(u, v)
                return sf * (1 + r + r**2 / 3) * torch.exp(-r)

            k, k_star = kern(a, a) + sn * torch.eye(a.shape[0], dtype=F64), kern(b, a)
            target = (y[s, :, o] - y_shift[s, o]) / y_scale[s, o]
            m_s.append(k_star @ torch.linalg.solve(k, target) * y_scale[s, o] + y_shift[s, o])
            v_s.append((sf - (k_star * torch.linalg.solve(k, k_star.T).T).sum(1)) * y_scale[s, o] ** 2)
        means.append(torch.stack(m_s, -1))
        variances.append(torch.stack(v_s, -1))
    return torch.stack(means), torch.stack(variances)


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize(
    "mode, standardize, normalize",
    [("faithful", False, "max_abs"), ("faithful", False, "mean_std"), ("faithful", True, "mean_std"),
     ("fitted", False, "max_abs")],
)
def test_fast_posterior_equals_slow_reference(mode, standardize, normalize, kernel):
    seeds, in_dim, out_dim = (0, 1), 3, 2
    x, y = random_data(seeds, 80, in_dim, out_dim)
    q = torch.randn(2, 25, in_dim, dtype=F64)
    config = ModelConfig(name="gp", gp_mode=mode, gp_fit_iters=20, standardize=standardize, gp_kernel=kernel,
                         gp_normalize=normalize)
    model = GaussianProcess(in_dim=in_dim, out_dim=out_dim, config=config, dtype=F64,
                            generators=[torch.Generator().manual_seed(s) for s in seeds])
    model.fit(x, y)
    if mode == "faithful" and not standardize and normalize == "max_abs":  # one scalar per seed, no shift
        x_shift, y_shift = torch.zeros(2, 1, dtype=F64), torch.zeros(2, out_dim, dtype=F64)
        x_scale = x.abs().amax((1, 2))[:, None]
        y_scale = y.abs().amax((1, 2))[:, None].expand(-1, out_dim)
    elif mode == "faithful" and not standardize:  # one scalar mean and std per seed over the whole matrix
        x_shift, x_scale = x.mean((1, 2))[:, None], x.std((1, 2), correction=0)[:, None]
        y_shift = y.mean((1, 2))[:, None].expand(-1, out_dim)
        y_scale = y.std((1, 2), correction=0)[:, None].expand(-1, out_dim)
    else:  # per-dimension standardisation
        x_shift, x_scale = x.mean(1), x.std(1, correction=0)
        y_shift, y_scale = y.mean(1), y.std(1, correction=0)
    mean, var = _reference_posterior(model, x, y, q, x_shift, x_scale, y_shift, y_scale)
    pred = model.predict(q)
    torch.testing.assert_close(pred.mean, mean, rtol=0, atol=1e-6)
    torch.testing.assert_close(pred.epistemic, var, rtol=0, atol=1e-6)


@pytest.mark.parametrize("kernel", KERNELS)
def test_prediction_blocks_do_not_change_the_result(monkeypatch, kernel):
    # The cross-kernel is computed a block at a time (GPs, then query rows); any blocking gives the same numbers.
    x, y = random_data((0, 1), 60, 3, 4)
    q = torch.randn(2, 40, 3, dtype=F64)
    model = make_gp(seeds=(0, 1), in_dim=3, out_dim=4, kernel=kernel)
    model.fit(x, y)
    monkeypatch.setitem(gp_module._BLOCK_ELEMENTS, "cpu", 2**30)  # all 8 (or 2 shared) GPs in one batched call
    whole = model.predict(q)
    monkeypatch.setitem(gp_module._BLOCK_ELEMENTS, "cpu", 7 * 60)  # one GP at a time, 7 query rows per block
    pieces = model.predict(q)
    for got, want in zip(pieces, whole):
        torch.testing.assert_close(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "kernel, normalize", [("per_output", "max_abs"), ("shared", "mean_std"), ("shared", "max_abs")]
)
@pytest.mark.parametrize("mode", ["faithful", "fitted"])
def test_batched_equals_separate(mode, kernel, normalize):
    # Seed independence: each seed's draws, normalisation, fit and posterior are its own.
    seeds, in_dim, out_dim = (0, 1, 2), 3, 2
    x, y = random_data(seeds, 50, in_dim, out_dim)
    x[1] = 3 * x[1] + 2  # seeds with different scales and shifts: one seed's statistics must not leak into another
    q = torch.randn(3, 20, in_dim, dtype=F64)
    options = dict(in_dim=in_dim, out_dim=out_dim, iters=10, fit_points=30, kernel=kernel, normalize=normalize)
    batched = make_gp(mode, seeds, **options)
    batched.fit(x, y)
    together = batched.predict(q)
    for k, seed in enumerate(seeds):
        alone = make_gp(mode, (seed,), **options)
        alone.fit(x[k : k + 1], y[k : k + 1])
        single = alone.predict(q[k : k + 1])
        for got, want in zip(together, single):
            torch.testing.assert_close(got[k : k + 1], want, rtol=0, atol=1e-6)


@pytest.mark.parametrize("kernel", KERNELS)
def test_mean_without_variance_equals_mean_with_variance(kernel):
    x, y = random_data((0, 1), 60, 4, 3)
    q = torch.randn(2, 30, 4)
    model = make_gp(seeds=(0, 1), in_dim=4, out_dim=3, dtype=torch.float32, kernel=kernel)
    model.fit(x.float(), y.float())
    fast, full = model.predict(q, variance=False), model.predict(q)
    assert fast.epistemic is None and fast.aleatoric is None
    assert torch.equal(fast.mean, full.mean)
    assert full.mean.dtype == full.epistemic.dtype == full.aleatoric.dtype == torch.float32
    assert full.mean.shape == full.epistemic.shape == full.aleatoric.shape == (2, 30, 3)
    assert (full.epistemic >= 0).all()


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("mode", ["faithful", "fitted"])
def test_a_pickle_holds_the_data_not_the_factor_and_predicts_the_same(mode, kernel):
    # A checkpoint of a GP cell: the posterior is rebuilt on unpickling, bit for bit, from a file a fraction of the
    # N × N Cholesky factors' size.
    n, in_dim, out_dim = 600, 4, 3
    x, y = random_data((0, 1), n, in_dim, out_dim)
    q = torch.randn(2, 30, in_dim, dtype=F64)
    model = make_gp(mode, (0, 1), in_dim=in_dim, out_dim=out_dim, iters=5, kernel=kernel)
    model.fit(x, y)
    data = pickle.dumps(model)
    factors_bytes = model._posterior["chol"].numel() * 8
    assert len(data) < factors_bytes / 5
    restored = pickle.loads(data)
    for got, want in zip(restored.predict(q), model.predict(q)):
        assert torch.equal(got, want)
    assert torch.equal(restored.jitter, model.jitter)
    x2, y2 = random_data((0, 1), n, in_dim, out_dim, seed=2)  # and it goes on fitting as the original would
    got, want = restored.fit(x2, y2), model.fit(x2, y2)
    np.testing.assert_array_equal(got.train_loss, want.train_loss)
    np.testing.assert_array_equal(got.epochs, want.epochs)
    for got, want in zip(restored.predict(q), model.predict(q)):
        assert torch.equal(got, want)


def test_a_pickle_from_before_the_data_was_kept_loads_with_its_posterior():
    model = make_gp()
    model.fit(*toy())
    old_state = {k: v for k, v in model.__dict__.items() if k != "_data"}  # the posterior, as pickles held it
    restored = GaussianProcess.__new__(GaussianProcess)
    restored.__setstate__(old_state)
    assert torch.equal(restored.predict(GRID).mean, model.predict(GRID).mean)


def test_an_unfitted_pickle_stays_unfitted():
    restored = pickle.loads(pickle.dumps(make_gp()))
    with pytest.raises(RuntimeError, match="before fit"):
        restored.predict(GRID)


@pytest.mark.parametrize("kernel, normalize", [("per_output", "max_abs"), ("shared", "mean_std")])
def test_float32_mean_tracks_float64(kernel, normalize):
    x, y = random_data((0,), 200, 6, 3)
    q = torch.randn(1, 50, 6, dtype=F64)
    options = dict(in_dim=6, out_dim=3, kernel=kernel, normalize=normalize)
    m32, m64 = make_gp(dtype=torch.float32, **options), make_gp(**options)
    m32.fit(x, y)
    m64.fit(x, y)
    torch.testing.assert_close(m32.predict(q, variance=False).mean.double(), m64.predict(q).mean, rtol=0, atol=1e-4)


def test_jitter_escalation_and_divergence():
    ones = torch.ones(20, 20, dtype=F64)  # rank one: exact Cholesky fails at the second pivot
    good = torch.eye(20, dtype=F64)
    k = torch.stack([good, ones])
    chol, jitter = gp_module._cholesky_with_jitter(k, torch.ones(2, dtype=F64))
    assert jitter[0] == 0 and jitter[1] > 0
    torch.testing.assert_close(chol @ chol.transpose(1, 2), k + jitter[:, None, None] * good)

    model = make_gp(in_dim=2, out_dim=1)
    model.log_lengthscale.fill_(float("nan"))  # hyperparameters gone bad: no jitter can save the factorisation
    with pytest.raises(ModelDiverged):
        model.fit(*random_data((0,), 20, 2, 1))


def test_bad_inputs_raise_clear_errors():
    model = make_gp(seeds=(0, 1), in_dim=2, out_dim=1)
    x, y = random_data((0, 1), 10, 2, 1)
    with pytest.raises(RuntimeError, match="before fit"):
        model.predict(x)
    bad_x, bad_y = x.clone(), y.clone()
    bad_x[1, 3, 0] = float("nan")
    bad_y[0, 2, 0] = float("inf")
    with pytest.raises(ValueError, match="inputs"):
        model.fit(bad_x, y)
    with pytest.raises(ValueError, match="targets"):
        model.fit(x, bad_y)
    with pytest.raises(ValueError, match="empty buffer"):
        model.fit(x[:, :0], y[:, :0])
    with pytest.raises(ValueError, match="targets must have shape"):
        model.fit(x, y[:1])
    with pytest.raises(ValueError, match="same number of rows"):
        model.fit(x, y[:, :5])
    model.fit(x, y)
    with pytest.raises(ValueError, match="queries contains NaN"):
        model.predict(bad_x)
    with pytest.raises(ValueError, match=r"queries must have shape \(S=2 × B × 2\)"):
        model.predict(x[..., :1])
    with pytest.raises(ValueError, match="faithful, fitted"):
        GaussianProcess(in_dim=1, out_dim=1, config=ModelConfig(name="gp", gp_mode="magic"),
                        generators=[torch.Generator()])
    with pytest.raises(ValueError, match="gp_kernel 'magic'; valid values: shared, per_output"):
        GaussianProcess(in_dim=1, out_dim=1, config=ModelConfig(name="gp", gp_kernel="magic"),
                        generators=[torch.Generator()])
    with pytest.raises(ValueError, match="gp_normalize 'magic'; valid values: mean_std, max_abs"):
        GaussianProcess(in_dim=1, out_dim=1, config=ModelConfig(name="gp", gp_normalize="magic"),
                        generators=[torch.Generator()])


# ------------------------------------------------------------------------------------------ the shared kernel


def _matern52_plain(a, b, lengthscale):
    """σ_f² = 1 Matérn-5/2 between the rows of a and b, written out: r = √5 ‖(a − b) / ℓ‖."""
    r = math.sqrt(5) * torch.cdist(a / lengthscale, b / lengthscale)
    return (1 + r + r**2 / 3) * torch.exp(-r)


def test_shared_mean_std_posterior_equals_direct_computation():
    # The authors' GP (GPflow GPR, one Matern52 on multi-output Y, X and Y each normalised by one scalar mean and
    # std, noise 1e-3), written out per seed in float64 with a dense solve.
    seeds, in_dim, out_dim = (0, 1, 2), 3, 4
    x, y = random_data(seeds, 90, in_dim, out_dim)
    x, y = 2 * x + 0.7, 5 * y - 1.5  # a shift, so that the mean matters
    q = 2 * torch.randn(3, 30, in_dim, dtype=F64) + 0.7
    model = make_gp(seeds=seeds, in_dim=in_dim, out_dim=out_dim, kernel="shared", normalize="mean_std")
    model.fit(x, y)
    pred = model.predict(q)
    for s in range(len(seeds)):
        mean_x, std_x = x[s].mean(), x[s].std(correction=0)
        mean_y, std_y = y[s].mean(), y[s].std(correction=0)
        train, query = (x[s] - mean_x) / std_x, (q[s] - mean_x) / std_x
        ls = model.lengthscale[s, 0]  # (in,): one lengthscale per input dimension
        k = _matern52_plain(train, train, ls) + FAITHFUL_NOISE * torch.eye(train.shape[0], dtype=F64)
        k_star = _matern52_plain(query, train, ls)  # (B × N)
        mean = k_star @ torch.linalg.solve(k, (y[s] - mean_y) / std_y) * std_y + mean_y  # (B × out)
        latent = 1 - (k_star * torch.linalg.solve(k, k_star.T).T).sum(1)  # (B,), the same for every output
        torch.testing.assert_close(pred.mean[s], mean, rtol=0, atol=1e-6)
        variance = (latent * std_y**2)[:, None].expand(-1, out_dim)
        torch.testing.assert_close(pred.epistemic[s], variance, rtol=0, atol=1e-6)
        noise = torch.full((30, out_dim), FAITHFUL_NOISE * float(std_y) ** 2, dtype=F64)
        torch.testing.assert_close(pred.aleatoric[s], noise)


def test_shared_lengthscales_per_input_dimension_drawn_once_per_seed():
    seeds, in_dim, out_dim = (0, 1, 2), 4, 3
    a = make_gp(seeds=seeds, in_dim=in_dim, out_dim=out_dim, kernel="shared")
    b = make_gp(seeds=seeds, in_dim=in_dim, out_dim=out_dim, kernel="shared")
    assert a.lengthscale.shape == (3, 1, in_dim)  # per seed and input dimension, not per output
    assert a.signal_variance.shape == a.noise_variance.shape == a.jitter.shape == (3, 1)
    # Drawn at construction, as 1 − U[0, 1), from the seed's own generator: its first `in_dim` uniforms.
    for k, seed in enumerate(seeds):
        expected = 1 - torch.rand(in_dim, generator=torch.Generator().manual_seed(seed), dtype=F64)
        torch.testing.assert_close(a.lengthscale[k, 0], expected, rtol=1e-15, atol=0)
    assert torch.equal(a.lengthscale, b.lengthscale)
    assert ((a.lengthscale > 0) & (a.lengthscale <= 1)).all()
    assert all(not torch.equal(a.lengthscale[i], a.lengthscale[j]) for i in range(3) for j in range(i))
    before = a.lengthscale.clone()
    x, y = random_data(seeds, 40, in_dim, out_dim)
    a.fit(x, y)
    a.fit(x[:, :20], y[:, :20])
    assert torch.equal(a.lengthscale, before)  # never fitted: kept across episodes
    assert torch.equal(a.signal_variance, torch.ones(3, 1, dtype=F64))
    torch.testing.assert_close(a.noise_variance, torch.full((3, 1), FAITHFUL_NOISE, dtype=F64))


def test_mean_std_normalisation_recomputed_at_each_fit():
    seeds, in_dim, out_dim = (0, 1), 3, 2
    x1, y1 = random_data(seeds, 50, in_dim, out_dim, seed=1)
    x2, y2 = random_data(seeds, 70, in_dim, out_dim, seed=2)
    x2, y2 = 4 * x2 - 3, 10 * y2 + 6  # the second buffer on another scale and shift
    q = 4 * torch.randn(2, 20, in_dim, dtype=F64) - 3
    options = dict(seeds=seeds, in_dim=in_dim, out_dim=out_dim, kernel="shared", normalize="mean_std")
    twice, fresh, stale = make_gp(**options), make_gp(**options), make_gp(**options)
    twice.fit(x1, y1)
    twice.fit(x2, y2)
    fresh.fit(x2, y2)
    for got, want in zip(twice.predict(q), fresh.predict(q)):
        torch.testing.assert_close(got, want, rtol=0, atol=1e-12)
    # The scalars are the data's: inputs 2x + 1 and targets 10y + 5 give the same normalised problem, so the mean
    # maps to 10 · mean + 5 and the variances × 100.
    stale.fit(2 * x2 + 1, 10 * y2 + 5)
    base, moved = fresh.predict(q), stale.predict(2 * q + 1)
    torch.testing.assert_close(moved.mean, 10 * base.mean + 5, rtol=1e-9, atol=1e-9)
    torch.testing.assert_close(moved.epistemic, 100 * base.epistemic, rtol=1e-7, atol=1e-12)
    torch.testing.assert_close(moved.aleatoric, 100 * base.aleatoric, rtol=1e-12, atol=0)


@pytest.mark.parametrize("mode", ["faithful", "fitted"])
def test_shared_equals_per_output_with_one_output(mode):
    # With one output the two layouts are the same model: the same draws (in uniforms per seed), the same fit.
    x, y = random_data((0, 1), 60, 3, 1)
    q = torch.randn(2, 15, 3, dtype=F64)
    shared, per_output = (make_gp(mode, (0, 1), in_dim=3, iters=10, kernel=k, fit_points=40) for k in KERNELS)
    torch.testing.assert_close(shared.lengthscale, per_output.lengthscale, rtol=0, atol=0)
    shared.fit(x, y)
    per_output.fit(x, y)
    for got, want in zip(shared.predict(q), per_output.predict(q)):
        torch.testing.assert_close(got, want, rtol=0, atol=1e-12)


def test_fitted_shared_ties_hyperparameters_and_improves_likelihood():
    seeds, in_dim, out_dim = (0, 1), 3, 3
    x, y = random_data(seeds, 120, in_dim, out_dim)
    y = y * torch.tensor([1.0, 3.0, 0.2], dtype=F64)  # outputs on different scales: standardised per dimension
    q = torch.randn(2, 10, in_dim, dtype=F64)
    short, long = (make_gp("fitted", seeds, in_dim=in_dim, out_dim=out_dim, iters=i, kernel="shared") for i in (1, 40))
    start = long.log_lengthscale.clone()
    first, last = short.fit(x, y), long.fit(x, y)
    # One hyperparameter set per seed for all outputs.
    assert long.lengthscale.shape == (2, 1, in_dim)
    assert long.signal_variance.shape == long.noise_variance.shape == (2, 1)
    assert (long.log_lengthscale - start).abs().max() > 0.1  # it did move
    # The likelihood (per point, mean over outputs) improves over the first step's.
    assert (last.train_loss < first.train_loss - 0.05).all(), (first.train_loss, last.train_loss)
    # The noise in normalised units is one number per seed: in data units it is that times each output's std².
    pred = long.predict(q)
    per_output_noise = pred.aleatoric[:, 0] / y.std(1, correction=0).square()
    torch.testing.assert_close(per_output_noise, long.noise_variance.expand(-1, out_dim), rtol=1e-12, atol=0)
    # The reported loss is the mean over outputs of each output's NLL per point at the tied parameters.
    xs = (x - x.mean(1, keepdim=True)) / x.std(1, keepdim=True, correction=0)
    ys = (y - y.mean(1, keepdim=True)) / y.std(1, keepdim=True, correction=0)
    params = (long.log_lengthscale[:, 0], long.log_signal[:, 0],
              (long.noise_variance[:, 0] - gp_module.NOISE_FLOOR).log())
    nll, _ = gp_module._nll_and_grad(xs, ys, *params)
    torch.testing.assert_close(torch.as_tensor(last.train_loss), nll / out_dim, rtol=1e-6, atol=1e-8)


def test_fitted_shared_steps_follow_the_summed_likelihood():
    # Reference: Adam (lr 0.05) on Σ_outputs −log p(y_o) / M of one kernel per seed, gradients by autograd through a
    # dense MultivariateNormal, on all rows (fit_points ≥ N: no subset), from the model's initial values.
    seeds, in_dim, out_dim, n, iters = (0, 1), 2, 3, 40, 4
    x, y = random_data(seeds, n, in_dim, out_dim)
    model = make_gp("fitted", seeds, in_dim=in_dim, out_dim=out_dim, iters=iters, kernel="shared", fit_points=n)
    leaves = [p[:, 0].clone().requires_grad_(True) for p in (model.log_lengthscale, model.log_signal, model.log_noise)]
    model.fit(x, y)
    xs = (x - x.mean(1, keepdim=True)) / x.std(1, keepdim=True, correction=0)
    ys = (y - y.mean(1, keepdim=True)) / y.std(1, keepdim=True, correction=0)
    optimiser = torch.optim.Adam(leaves, lr=gp_module.LEARNING_RATE)
    for _ in range(iters):
        log_ls, log_sf, log_sn = leaves
        z = xs / log_ls.exp()[:, None]
        r = math.sqrt(5) * torch.cdist(z, z)
        k = log_sf.exp()[:, None, None] * (1 + r + r**2 / 3) * torch.exp(-r)
        k = k + (gp_module.NOISE_FLOOR + log_sn.exp())[:, None, None] * torch.eye(n, dtype=F64)
        mvn = torch.distributions.MultivariateNormal(torch.zeros(n, dtype=F64), k)
        loss = -mvn.log_prob(ys.permute(2, 0, 1)).sum(0) / n  # (S,), summed over the outputs
        optimiser.zero_grad()
        loss.sum().backward()
        optimiser.step()
    torch.testing.assert_close(model.log_lengthscale[:, 0], leaves[0].detach(), rtol=0, atol=1e-8)
    torch.testing.assert_close(model.log_signal[:, 0], leaves[1].detach(), rtol=0, atol=1e-8)
    torch.testing.assert_close(model.log_noise[:, 0], leaves[2].detach(), rtol=0, atol=1e-8)


def test_cross_kernel_cut_changes_only_negligible_entries():
    # The shared kernel's cross-kernel clamps r at CROSS_KERNEL_R_MAX (torch's float32 exp is slow beyond ≈ 87.3):
    # below the cut the correlation is unchanged, beyond it is c(87) ≈ 4e-35 instead of something smaller.
    r = torch.tensor([0.0, 0.5, 3.0, 40.0, 86.9, 87.0, 87.5, 89.0, 200.0, 1e4])
    exact = gp_module._matern52(r.double().square())
    cut = gp_module._matern52(r.double().square(), torch.float32, gp_module.CROSS_KERNEL_R_MAX)
    below = r <= gp_module.CROSS_KERNEL_R_MAX
    torch.testing.assert_close(cut[below].double(), exact[below], rtol=1e-6, atol=0)
    assert (cut[~below] == cut[5]).all() and 0 < cut[5] < 5e-35
    # Far from every training point the shared GP's mean is the prior mean (m_Y) and its variance the prior's.
    x, y = random_data((0, 1), 60, 3, 2)
    model = make_gp(seeds=(0, 1), in_dim=3, out_dim=2, kernel="shared", normalize="mean_std", dtype=torch.float32)
    model.fit(x.float(), y.float())
    far = model.predict(torch.full((2, 4, 3), 1e3))
    torch.testing.assert_close(far.mean, y.float().mean((1, 2))[:, None, None].expand(-1, 4, 2), rtol=1e-6, atol=1e-30)
    prior = y.float().std((1, 2), correction=0).square()[:, None, None].expand(-1, 4, 2)
    torch.testing.assert_close(far.epistemic, prior, rtol=1e-6, atol=0)
