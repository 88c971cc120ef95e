"""The shared training loop: batched equals separate (seeds and members), early stopping, warm start, Adam, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from mbrl_mujoco.config import ModelConfig, TrainConfig
from mbrl_mujoco.models import ModelDiverged, model_class
from mbrl_mujoco.models import training

NN_MODELS = ("det_nn", "det_ensemble", "anchored_ensemble", "concrete_dropout")
F64 = torch.float64



def toy(n_seeds: int, n: int, *, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Noisy sin data on [−1, 1], different for every seed: inputs and targets `(S × n × 1)` in float64."""
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(n_seeds, n, 1, generator=g, dtype=F64) * 2 - 1
    return x, torch.sin(3 * x) + 0.1 * torch.randn(n_seeds, n, 1, generator=g, dtype=F64)


def make(name: str, seeds, *, hidden=(16, 16), members=3, dtype=F64, **train):
    train = {"max_epochs": 30, "patience": 2, "lr": 1e-2, **train}
    config = ModelConfig(name, hidden=hidden, members=members, mc_samples=7, train=TrainConfig(**train))
    generators = [torch.Generator().manual_seed(s) for s in seeds]
    return model_class(name)(in_dim=1, out_dim=1, config=config, generators=generators, dtype=dtype)


def predict_all(model, queries):
    return [None if v is None else v.clone() for v in model.predict(queries)]


@pytest.mark.parametrize("name", NN_MODELS)
def test_batched_seeds_equal_separate_models(name):
    """S = 3 trained and queried in one call gives each seed what an S = 1 model with its generator gives."""
    seeds = (4, 5, 6)
    x, y = toy(3, 80)
    queries = torch.linspace(-2, 2, 9, dtype=F64).view(1, -1, 1).expand(3, -1, -1)
    batched = make(name, seeds)
    report = batched.fit(x, y)
    together = predict_all(batched, queries)
    for k, seed in enumerate(seeds):
        alone = make(name, (seed,))
        alone_report = alone.fit(x[k : k + 1], y[k : k + 1])
        np.testing.assert_array_equal(alone_report.epochs, report.epochs[k : k + 1])
        np.testing.assert_allclose(alone_report.val_loss, report.val_loss[k : k + 1], rtol=1e-9)
        for p_batched, p_alone in zip(batched.parameters(), alone.parameters()):
            rows = p_batched.shape[0] // 3
            torch.testing.assert_close(p_batched[k * rows : (k + 1) * rows], p_alone, atol=1e-6, rtol=0)
        for v_batched, v_alone in zip(together, predict_all(alone, queries[:1])):
            assert (v_batched is None) == (v_alone is None)
            if v_alone is not None:
                torch.testing.assert_close(v_batched[k : k + 1], v_alone, atol=1e-6, rtol=0)
    # Members stopped at different epochs, so the per-member bookkeeping was exercised.
    assert len(set(report.epochs.ravel().tolist())) > 1


def _init_generator_state(name, seed):
    """The seed's generator state right after a model's construction (what its first fit starts from)."""
    model = make(name, (seed,))
    return model, model.generators[0].get_state()


def test_ensemble_member_equals_that_network_alone():
    """Member e of a batched ensemble ends where a single network with e's initial weights and the same data
    stream ends, although the members stop at different epochs."""
    x, y = toy(1, 80)
    ensemble, state = _init_generator_state("det_ensemble", 5)
    initial = [p.detach().clone() for p in ensemble.parameters()]
    report = ensemble.fit(x, y)
    assert len(set(report.epochs[0])) > 1, "members should stop at different epochs for this test to bite"
    queries = torch.linspace(-2, 2, 9, dtype=F64).view(1, -1, 1)
    members = ensemble.member_predictions(queries)
    for e in range(ensemble.members):
        alone = make("det_nn", (0,))
        with torch.no_grad():
            for p_alone, p_init in zip(alone.parameters(), initial):
                p_alone.copy_(p_init[e : e + 1])
        alone.generators[0].set_state(state)
        alone_report = alone.fit(x, y)
        assert alone_report.epochs[0] == report.epochs[0, e]
        for p_alone, p_ens in zip(alone.parameters(), ensemble.parameters()):
            torch.testing.assert_close(p_alone, p_ens[e : e + 1], atol=1e-6, rtol=0)
        torch.testing.assert_close(alone.predict(queries).mean, members[:, e], atol=1e-6, rtol=0)


@pytest.mark.parametrize("name", ["det_ensemble", "anchored_ensemble"])
def test_member_result_does_not_depend_on_its_siblings(name):
    """Re-drawing members 1… (and their anchors) leaves member 0's training result unchanged."""
    x, y = toy(1, 80)
    a, state = _init_generator_state(name, 7)
    b = make(name, (7,))
    with torch.no_grad():
        for p in b.parameters():
            p[1:] = torch.randn(p[1:].shape, generator=torch.Generator().manual_seed(99), dtype=F64) * 0.3
        for anchor, p in zip(getattr(b, "anchors", []), b.parameters()):
            anchor[1:] = p[1:]
    b.generators[0].set_state(state)
    report_a, report_b = a.fit(x, y), b.fit(x, y)
    assert report_a.epochs[0, 0] == report_b.epochs[0, 0]
    for pa, pb in zip(a.parameters(), b.parameters()):
        torch.testing.assert_close(pa[0], pb[0], atol=1e-6, rtol=0)
    assert not torch.allclose(a.parameters()[0][1], b.parameters()[0][1])


def test_early_stopping_restores_each_members_best_weights():
    """Each member ends at its best validation epoch; it stops `patience` epochs after it, unless the budget ends."""
    x, y = toy(2, 100)
    model = make("det_ensemble", (1, 2), max_epochs=40, patience=3, lr=3e-2)
    history, held_out = [], {}
    objective = model.objective

    def spy(xb, yb, live):
        loss = objective(xb, yb, live)
        if not torch.is_grad_enabled():  # the validation pass
            history.append(loss.clone())
            held_out["x"], held_out["y"] = xb, yb
        return loss

    model.objective = spy
    report = model.fit(x, y)
    val = torch.stack(history).view(len(history), 2, 3).numpy()  # epoch × seed × member
    for s in range(2):
        for e in range(3):
            run = val[: report.epochs[s, e], s, e]
            assert report.val_loss[s, e] == run.min()
            if report.epochs[s, e] < 40:
                assert len(run) - 1 - int(np.argmin(run)) == 3
    with torch.no_grad():
        now = objective(held_out["x"], held_out["y"], torch.ones(2, dtype=torch.bool)).view(2, 3).numpy()
    np.testing.assert_allclose(now, report.val_loss, rtol=1e-12)


def test_warm_start_continues_from_the_last_fit():
    """A second fit starts from the first fit's weights: one more epoch stays near them and keeps the low loss."""
    x, y = toy(1, 200)
    model = make("det_nn", (3,), max_epochs=60, patience=60, lr=3e-3)
    first = model.fit(x, y)
    after_first = [p.detach().clone() for p in model.parameters()]
    fresh = make("det_nn", (3,), max_epochs=1, patience=1, lr=3e-3)
    fresh_loss = fresh.fit(x, y).train_loss[0]
    model.config = ModelConfig("det_nn", hidden=(16, 16), train=TrainConfig(max_epochs=1, lr=1e-4))
    second = model.fit(x, y)
    assert second.train_loss[0] < 1.5 * first.train_loss[0] < fresh_loss / 3
    moved = sum(float((p.detach() - q).square().sum()) for p, q in zip(model.parameters(), after_first))
    norm = sum(float(q.square().sum()) for q in after_first)
    assert 0 < moved < 1e-3 * norm


def test_masked_adam_is_adam_and_freezes_inactive_members(monkeypatch):
    """With ε = 0 the Keras-form update equals torch's Adam; members outside `active` do not move at all."""
    monkeypatch.setattr(training, "_ADAM_EPS", 0.0)
    g = torch.Generator().manual_seed(0)
    target = torch.randn(4, 3, 2, generator=g, dtype=F64)
    ours = torch.randn(4, 3, 2, generator=g, dtype=F64).requires_grad_()
    ref = ours.detach().clone().requires_grad_()
    adam, torch_adam = training._MaskedAdam([ours], lr=0.05), torch.optim.Adam([ref], lr=0.05, eps=0.0)
    active = torch.ones(4, dtype=torch.bool)
    for step in range(30):
        if step == 20:
            active[1] = False
            frozen = ours.detach()[1].clone()
        (grad,) = torch.autograd.grad((ours - target).pow(4).sum(), [ours])
        adam.step([grad], active)
        if step < 20:
            torch_adam.zero_grad()
            (ref - target).pow(4).sum().backward()
            torch_adam.step()
            torch.testing.assert_close(ours.detach(), ref.detach(), atol=1e-12, rtol=1e-10)
    torch.testing.assert_close(ours.detach()[1], frozen, atol=0, rtol=0)
    assert not torch.equal(ours.detach()[0], ref.detach()[0])  # the others kept going


# --- bad input ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("array", ["inputs", "targets"])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_training_data_is_named(array, bad):
    x, y = toy(2, 30)
    (x if array == "inputs" else y)[1, 4, 0] = bad
    with pytest.raises(ValueError, match=array):
        make("det_nn", (0, 1)).fit(x, y)


def test_non_finite_queries_are_named():
    model = make("det_ensemble", (0,))
    model.fit(*toy(1, 30))
    queries = torch.zeros(1, 5, 1, dtype=F64)
    queries[0, 2, 0] = math.nan
    with pytest.raises(ValueError, match="queries"):
        model.predict(queries)


def test_empty_buffer_and_wrong_shapes_are_refused():
    model = make("concrete_dropout", (0, 1))
    with pytest.raises(ValueError, match="empty buffer"):
        model.fit(torch.zeros(2, 0, 1, dtype=F64), torch.zeros(2, 0, 1, dtype=F64))
    with pytest.raises(ValueError, match="at least 2"):
        model.fit(torch.zeros(2, 1, 1, dtype=F64), torch.zeros(2, 1, 1, dtype=F64))
    with pytest.raises(ValueError, match=r"inputs must have shape \(S=2"):
        model.fit(torch.zeros(3, 10, 1, dtype=F64), torch.zeros(3, 10, 1, dtype=F64))
    with pytest.raises(ValueError, match="same number of rows"):
        model.fit(torch.zeros(2, 10, 1, dtype=F64), torch.zeros(2, 9, 1, dtype=F64))
    with pytest.raises(ValueError, match="queries must have shape"):
        model.predict(torch.zeros(2, 5, 3, dtype=F64))


@pytest.mark.parametrize("name", NN_MODELS)
def test_huge_learning_rate_is_reported_as_divergence(name):
    x, y = toy(2, 60)
    with pytest.raises(ModelDiverged, match="seed 0"):
        make(name, (0, 1), dtype=torch.float32, lr=1e8).fit(x.float(), y.float())


def test_divergence_names_the_seed_that_diverged():
    """Finite data whose squared error overflows: only seed 1 is named, and nothing is returned."""
    x, y = toy(2, 60)
    y[1] *= 1e200
    with pytest.raises(ModelDiverged, match="for seed 1 member 0, seed 1 member 1, seed 1 member 2;"):
        make("det_ensemble", (0, 1)).fit(x, y)


def test_without_validation_split_the_training_loss_is_monitored():
    report = make("det_nn", (0,), val_fraction=0.0, max_epochs=3).fit(*toy(1, 40))
    assert report.epochs[0] == 3 and report.val_loss[0] == report.train_loss[0]
