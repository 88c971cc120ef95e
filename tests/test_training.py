"""The shared training loop: batched equals separate (seeds and members), early stopping, warm start, Adam, bad input,
and the authors' Keras options (newest validation rows, a kept optimiser, Keras 2.3.1's restore, own member orders)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from mbrl_mujoco.config import ModelConfig, TrainConfig
from mbrl_mujoco.models import ModelDiverged, model_class
from mbrl_mujoco.models import training

from authors import AUTHORS_MODEL, AUTHORS_TRAIN, NN_MODELS

F64 = torch.float64

SETTINGS = ("ours", "authors")



def toy(n_seeds: int, n: int, *, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Noisy sin data on [−1, 1], different for every seed: inputs and targets `(S × n × 1)` in float64."""
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(n_seeds, n, 1, generator=g, dtype=F64) * 2 - 1
    return x, torch.sin(3 * x) + 0.1 * torch.randn(n_seeds, n, 1, generator=g, dtype=F64)


def make(name: str, seeds, *, hidden=(16, 16), members=3, dtype=F64, settings="ours", **train):
    """A model on 1-D data; `settings='authors'` sets every option at the authors' value (the explicit `train`
    keywords still win)."""
    authors = settings == "authors"
    train = {"max_epochs": 30, "patience": 2, "lr": 1e-2, **(AUTHORS_TRAIN if authors else {}), **train}
    options = AUTHORS_MODEL[name] if authors else {}
    config = ModelConfig(name, hidden=hidden, members=members, mc_samples=7, train=TrainConfig(**train), **options)
    generators = [torch.Generator().manual_seed(s) for s in seeds]
    return model_class(name)(in_dim=1, out_dim=1, config=config, generators=generators, dtype=dtype, capacity=2000)


def predict_all(model, queries):
    return [None if v is None else v.clone() for v in model.predict(queries)]


@pytest.mark.parametrize("settings", SETTINGS)
@pytest.mark.parametrize("name", NN_MODELS)
def test_batched_seeds_equal_separate_models(name, settings):
    """S = 3 trained and queried in one call gives each seed what an S = 1 model with its generator gives, over
    two fits (the second continues the first's optimiser under the authors' settings)."""
    seeds = (4, 5, 6)
    data = [toy(3, 80), toy(3, 110, seed=1)]
    queries = torch.linspace(-2, 2, 9, dtype=F64).view(1, -1, 1).expand(3, -1, -1)
    batched = make(name, seeds, settings=settings)
    reports = [batched.fit(x, y) for x, y in data]
    together = predict_all(batched, queries)
    for k, seed in enumerate(seeds):
        alone = make(name, (seed,), settings=settings)
        for (x, y), report in zip(data, reports):
            alone_report = alone.fit(x[k : k + 1], y[k : k + 1])
            np.testing.assert_array_equal(alone_report.epochs, report.epochs[k : k + 1])
            np.testing.assert_allclose(alone_report.val_loss, report.val_loss[k : k + 1], rtol=1e-9)
            np.testing.assert_allclose(alone_report.train_loss, report.train_loss[k : k + 1], rtol=1e-9)
        for p_batched, p_alone in zip(batched.parameters(), alone.parameters()):
            rows = p_batched.shape[0] // 3
            torch.testing.assert_close(p_batched[k * rows : (k + 1) * rows], p_alone, atol=1e-6, rtol=0)
        if settings == "authors":
            rows = alone.members
            assert torch.equal(batched.optimizer.t[k * rows : (k + 1) * rows], alone.optimizer.t)
        for v_batched, v_alone in zip(together, predict_all(alone, queries[:1])):
            assert (v_batched is None) == (v_alone is None)
            if v_alone is not None:
                torch.testing.assert_close(v_batched[k : k + 1], v_alone, atol=1e-6, rtol=0)
    # Members stopped at different epochs, so the per-member bookkeeping was exercised.
    assert len(set(reports[0].epochs.ravel().tolist())) > 1


@pytest.mark.parametrize("settings", SETTINGS)
def test_ensemble_member_equals_that_network_alone(settings):
    """Member e of a batched ensemble ends where a single network with e's initial weights and the same data
    stream ends, although the members stop at different epochs (the authors' settings but for member_order,
    since under 'own' member e reads the e-th of its seed's permutations)."""
    x, y = toy(1, 80)
    ensemble = make("det_ensemble", (5,), settings=settings, member_order="shared")
    state = ensemble.generators[0].get_state()
    initial = [p.detach().clone() for p in ensemble.parameters()]
    report = ensemble.fit(x, y)
    assert len(set(report.epochs[0])) > 1, "members should stop at different epochs for this test to bite"
    queries = torch.linspace(-2, 2, 9, dtype=F64).view(1, -1, 1)
    members = ensemble.member_predictions(queries)
    for e in range(ensemble.members):
        alone = make("det_nn", (0,), settings=settings)
        with torch.no_grad():
            for p_alone, p_init in zip(alone.parameters(), initial):
                p_alone.copy_(p_init[e : e + 1])
        alone.generators[0].set_state(state)
        alone_report = alone.fit(x, y)
        assert alone_report.epochs[0] == report.epochs[0, e]
        for p_alone, p_ens in zip(alone.parameters(), ensemble.parameters()):
            torch.testing.assert_close(p_alone, p_ens[e : e + 1], atol=1e-6, rtol=0)
        torch.testing.assert_close(alone.predict(queries).mean, members[:, e], atol=1e-6, rtol=0)


@pytest.mark.parametrize("settings", SETTINGS)
@pytest.mark.parametrize("name", ["det_ensemble", "anchored_ensemble"])
def test_member_result_does_not_depend_on_its_siblings(name, settings):
    """Re-drawing members 1… (and their anchors) leaves member 0's training result unchanged (under the authors'
    settings with its own minibatch orders and its own optimiser state).

    Only within a fit: how far a fit advances the seed's generator depends on when its last member stops, so a
    later fit's draws depend on the siblings (as the authors' consecutive Keras fits shared numpy's stream)."""
    x, y = toy(1, 80)
    seed = {"det_ensemble": 24, "anchored_ensemble": 14}[name]  # member 0 trains on well after a sibling stopped
    a = make(name, (seed,), settings=settings)
    state = a.generators[0].get_state()
    b = make(name, (seed,), settings=settings)
    with torch.no_grad():
        for p in b.parameters():
            p[1:] = torch.randn(p[1:].shape, generator=torch.Generator().manual_seed(99), dtype=F64) * 0.3
        for anchor, p in zip(getattr(b, "anchors", []), b.parameters()):
            anchor[1:] = p[1:]
    b.generators[0].set_state(state)
    report_a, report_b = a.fit(x, y), b.fit(x, y)
    # For the test to bite: member 0 still trained `patience` epochs after a sibling had stopped.
    assert report_a.epochs[0, 0] > report_a.epochs[0, 1:].min() + 2
    assert report_a.epochs[0, 0] == report_b.epochs[0, 0]
    assert report_a.val_loss[0, 0] == pytest.approx(report_b.val_loss[0, 0], rel=1e-9)
    assert report_a.epochs[0, 1:].tolist() != report_b.epochs[0, 1:].tolist()  # the siblings did change
    if settings == "authors":
        assert a.optimizer.t[0] == b.optimizer.t[0]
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


# --- the authors' Keras options ----------------------------------------------------------------------------------


def _spy(model):
    """Wrap `model.objective`: records every validation call (x, y, loss, a copy of the parameters after that
    epoch) in `calls['val']`, every minibatch (x, y, loss) in `calls['train']`."""
    calls = {"val": [], "train": []}
    objective = model.objective

    def spy(xb, yb, live):
        loss = objective(xb, yb, live)
        if torch.is_grad_enabled():
            calls["train"].append((xb.clone(), yb.clone(), loss.detach().clone()))
        else:
            params = [p.detach().clone() for p in model.parameters()]
            calls["val"].append((xb.clone(), yb.clone(), loss.clone(), params))
        return loss

    model.objective = spy
    return calls


@pytest.mark.parametrize(
    ("n", "val_fraction", "n_val"), [(45, 0.1, 5), (55, 0.1, 6), (10, 0.33, 4), (2, 0.1, 1), (5, 0.9, 4), (20, 0.0, 0)]
)
def test_newest_split_validates_the_last_rows_without_a_draw(n, val_fraction, n_val):
    """val_split 'newest' is Keras' validation_split: rows [int(N·(1 − f)):] validate (at least one row each
    side), in the order passed, and the generator only draws the minibatch orders. (int, not round: 10 rows at
    0.33 split at int(6.7) = 6; with 45 rows Keras keeps 5, where 'random' rounds 4.5 to 4.)"""
    x, y = toy(2, n)
    model = make("det_nn", (0, 1), val_split="newest", val_fraction=val_fraction, max_epochs=3, patience=10)
    states = [g.get_state() for g in model.generators]
    calls = _spy(model)
    report = model.fit(x, y)
    split_at = n - n_val
    assert len(calls["val"]) == (3 if n_val else 0)
    for xv, yv, _, _ in calls["val"]:
        assert torch.equal(xv, x[:, split_at:]) and torch.equal(yv, y[:, split_at:])
    # The first epoch's minibatches are the first rows in the seed's first permutation, and the fit's only draws
    # are its three epochs' permutations (none for the split).
    seen = torch.cat([xb for xb, _, _ in calls["train"][: math.ceil(split_at / 32)]], dim=1)
    for k, state in enumerate(states):
        g = torch.Generator().manual_seed(0)
        g.set_state(state)
        orders = [torch.randperm(split_at, generator=g) for _ in range(3)]
        assert torch.equal(seen[k], x[k, :split_at][orders[0]])
        assert torch.equal(g.get_state(), model.generators[k].get_state())
    # The report's validation loss is the objective on the newest rows with the weights the fit ended with.
    if n_val:
        with torch.no_grad():
            now = model.objective(x[:, split_at:], y[:, split_at:], torch.ones(2, dtype=torch.bool))
        np.testing.assert_allclose(now.numpy(), report.val_loss, rtol=1e-12)


def test_newest_rows_with_other_targets_show_in_the_validation_loss():
    """The newest 10 % have targets shifted by 3: under 'newest' the reported validation loss is about 3² = 9
    (they were never trained on), under 'random' it is far smaller (the shifted rows are mostly training rows)."""
    x, y = toy(1, 200)
    y[:, 180:] += 3.0
    newest = make("det_nn", (0,), val_split="newest", max_epochs=20, patience=20).fit(x, y)
    random = make("det_nn", (0,), max_epochs=20, patience=20).fit(x, y)
    assert 7 < newest.val_loss[0] < 11
    assert random.val_loss[0] < 4


def _steps(report_epochs, n_train, batch_size=32):
    return torch.as_tensor(report_epochs).flatten() * math.ceil(n_train / batch_size)


@pytest.mark.parametrize("keep", [True, False])
def test_kept_optimizer_counts_each_members_steps_and_keeps_its_moments(keep, monkeypatch):
    """keep_optimizer: one Adam for the model's life; its step count is per member and grows across fits by each
    member's own epochs × minibatches, and the second fit's first step starts from the first fit's moments.
    Without it every fit starts a new Adam at t = 0 with zero moments."""
    data = [toy(2, 80), toy(2, 120, seed=1)]  # 72 and 108 training rows: 3 and 4 minibatches
    seen = []  # (optimiser, t, first moments) as every step found them
    real_step = training._MaskedAdam.step

    def step(self, grads, active):
        seen.append((self, self.t if isinstance(self.t, int) else self.t.clone(), [m.clone() for m in self.m]))
        return real_step(self, grads, active)

    monkeypatch.setattr(training._MaskedAdam, "step", step)
    model = make("det_ensemble", (1, 2), keep_optimizer=keep)
    r1 = model.fit(*data[0])
    first, n_first = model.optimizer, len(seen)
    t1 = first.t if isinstance(first.t, int) else first.t.clone()
    m1 = [m.clone() for m in first.m]
    r2 = model.fit(*data[1])
    start_of_second = seen[n_first]
    assert n_first == r1.epochs.max() * 3 and len(seen) - n_first == r2.epochs.max() * 4
    if keep:
        assert model.optimizer is first and start_of_second[0] is first
        assert torch.equal(t1, _steps(r1.epochs, 72))
        assert torch.equal(model.optimizer.t, _steps(r1.epochs, 72) + _steps(r2.epochs, 108))
        assert len(set(model.optimizer.t.tolist())) > 1  # the members took different numbers of steps
        assert torch.equal(start_of_second[1], t1)
        assert all(m.any() and torch.equal(m, kept) for m, kept in zip(m1, start_of_second[2]))
    else:
        assert model.optimizer is not first and start_of_second[0] is model.optimizer
        assert t1 == r1.epochs.max() * 3 and model.optimizer.t == r2.epochs.max() * 4
        assert start_of_second[1] == 0 and not any(m.any() for m in start_of_second[2])


def test_per_member_adam_is_adam_per_member(monkeypatch):
    """The kept optimiser's update, member by member, is torch's Adam on that member alone, stepping only while
    the member is active (bias corrections from its own count; a stopped member's moments frozen, even with a
    non-finite gradient), also when a stopped member resumes in a later fit."""
    monkeypatch.setattr(training, "_ADAM_EPS", 0.0)
    g = torch.Generator().manual_seed(0)
    target = torch.randn(3, 4, 2, generator=g, dtype=F64)
    ours = torch.randn(3, 4, 2, generator=g, dtype=F64).requires_grad_()
    refs = [ours.detach()[k].clone().requires_grad_() for k in range(3)]
    adam = training._MaskedAdam([ours], lr=0.05, per_member=True)
    torch_adams = [torch.optim.Adam([r], lr=0.05, eps=0.0) for r in refs]
    for step in range(40):
        # Fit 1: steps 0–19, member 1 stops after step 7, member 2 after 14; fit 2: steps 20–39, all train.
        active = torch.tensor([True, step < 8 or step >= 20, step < 15 or step >= 20])
        (grad,) = torch.autograd.grad((ours - target).pow(4).sum(), [ours])
        grad = torch.where(active.view(-1, 1, 1), grad, math.nan)
        adam.step([grad], active)
        for k in range(3):
            if active[k]:
                torch_adams[k].zero_grad()
                (refs[k] - target[k]).pow(4).sum().backward()
                torch_adams[k].step()
        for k in range(3):
            torch.testing.assert_close(ours.detach()[k], refs[k].detach(), atol=1e-12, rtol=1e-10)
    assert adam.t.tolist() == [40, 28, 35]


def _epoch_train_losses(calls, n_epochs, n_train):
    """Per epoch the training loss per member: the minibatch losses weighted by their rows."""
    per_epoch = len(calls["train"]) // n_epochs
    out = []
    for epoch in range(n_epochs):
        batches = calls["train"][epoch * per_epoch : (epoch + 1) * per_epoch]
        out.append(sum(loss * xb.shape[1] for xb, _, loss in batches) / n_train)
    return torch.stack(out)


@pytest.mark.parametrize("restore", ["early_stop", "always"])
def test_restore_best_after_the_full_epoch_budget(restore):
    """No early stop within the budget: Keras 2.3.1 ('early_stop') keeps each member's last weights and reports
    its last epoch's losses; 'always' goes back to its best epoch and reports that one's."""
    x, y = toy(1, 100)
    model = make("det_ensemble", (3,), restore_best=restore, max_epochs=15, patience=100, lr=5e-2)
    calls = _spy(model)
    report = model.fit(x, y)
    assert (report.epochs == 15).all()
    val = torch.stack([loss for _, _, loss, _ in calls["val"]])  # epoch × member
    train_losses = _epoch_train_losses(calls, 15, 90)
    best = val.argmin(dim=0)
    assert (best < 14).any(), "some member's best epoch must not be its last for this test to bite"
    for e in range(3):
        epoch = 14 if restore == "early_stop" else int(best[e])
        for p, snapshot in zip(model.parameters(), calls["val"][epoch][3]):
            assert torch.equal(p.detach()[e], snapshot[e])
        assert report.val_loss[0, e] == val[epoch, e]
        assert report.train_loss[0, e] == pytest.approx(float(train_losses[epoch, e]), rel=1e-12)


@pytest.mark.parametrize("restore", ["early_stop", "always"])
def test_restore_best_when_early_stopping_fires(restore):
    """A member whose early stopping fires gets its best weights back under both settings; under 'early_stop' a
    member of the same fit that ran out of epochs first keeps its last ones."""
    x, y = toy(1, 100)
    model = make("det_ensemble", (3,), members=5, restore_best=restore, max_epochs=10, patience=3, lr=5e-2)
    calls = _spy(model)
    report = model.fit(x, y)
    epochs = report.epochs[0]
    val = torch.stack([loss for _, _, loss, _ in calls["val"]])
    kinds = set()
    for e in range(5):
        run = val[: epochs[e], e]
        fired = len(run) - 1 - int(run.argmin()) >= 3  # patience epochs without improvement
        assert fired == (epochs[e] < 10) or epochs[e] == 10
        kinds.add((fired, bool(epochs[e] < 10), int(run.argmin()) == len(run) - 1))
        epoch = int(run.argmin()) if fired or restore == "always" else int(epochs[e]) - 1
        for p, snapshot in zip(model.parameters(), calls["val"][epoch][3]):
            assert torch.equal(p.detach()[e], snapshot[e])
        assert report.val_loss[0, e] == val[epoch, e]
    # Members that stopped early, one that fired in the budget's last epoch, one that ran out unfired with its
    # best epoch before its last (where the two settings differ).
    assert {(True, True, False), (True, False, False), (False, False, False)} <= kinds, kinds


@pytest.mark.parametrize("order", ["own", "shared"])
def test_member_order(order):
    """'own': every member its own permutation of its seed's training rows each epoch, drawn from the seed's
    generator after the split, member after member; 'shared': one permutation per seed for all its members. The
    validation rows are the seed's in both."""
    x, y = toy(2, 40)
    model = make("det_ensemble", (1, 2), member_order=order, max_epochs=2, patience=10, batch_size=8)
    states = [g.get_state() for g in model.generators]
    calls = _spy(model)
    model.fit(x, y)
    n_val, n_train = 4, 36
    per_epoch = math.ceil(n_train / 8)
    for xv, _, _, _ in calls["val"]:
        assert xv.shape == (2, n_val, 1)
    for epoch in range(2):
        seen = torch.cat([xb for xb, _, _ in calls["train"][epoch * per_epoch : (epoch + 1) * per_epoch]], dim=1)
        assert seen.shape == ((6 if order == "own" else 2), n_train, 1)
        for s, state in enumerate(states):
            g_ref = torch.Generator().manual_seed(0)
            g_ref.set_state(state)
            split = torch.randperm(40, generator=g_ref)
            rows = x[s, split[n_val:]]
            draws_per_epoch = 3 if order == "own" else 1
            perms = [torch.randperm(n_train, generator=g_ref) for _ in range(2 * draws_per_epoch)]
            if order == "own":
                for e in range(3):
                    assert torch.equal(seen[3 * s + e], rows[perms[3 * epoch + e]])
                assert not torch.equal(seen[3 * s], seen[3 * s + 1]) and not torch.equal(seen[3 * s + 1], seen[3 * s + 2])
            else:
                assert torch.equal(seen[s], rows[perms[epoch]])
        assert not torch.equal(seen[0], seen[-1])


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
