"""Random shooting and exploration: correctness on toy models, the batched planner against a Python loop, the IG
selection rule, ε-greedy, and per-seed streams."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from mbrl_mujoco.config import ModelConfig, PlannerConfig
from mbrl_mujoco.models.base import DynamicsModel, FitReport, Prediction
from mbrl_mujoco.planning.exploration import Explorer, epsilon, information_gain
from mbrl_mujoco.planning.random_shooting import RandomShooting, score
from mbrl_mujoco.seeding import SeedStreams, seed_streams, uniform



class ToyTask:
    """Duck-typed task: a box of actions and a batched reward, without a MuJoCo model."""

    def __init__(self, obs_dim, act_low, act_high, reward):
        self.obs_dim = obs_dim
        self.act_low, self.act_high = np.asarray(act_low, float), np.asarray(act_high, float)
        self.act_dim = len(self.act_low)
        self._reward = reward

    def reward(self, obs, act):
        return self._reward(obs, act)


class LinearModel(DynamicsModel):
    """Δs = s A_k + a B_k for seed k (float64); epistemic = `epistemic_fn(s, a)` or None."""

    def __init__(self, A, B, epistemic_fn=None):
        A, B = torch.as_tensor(A, dtype=torch.float64), torch.as_tensor(B, dtype=torch.float64)
        super().__init__(
            in_dim=A.shape[1] + B.shape[1], out_dim=A.shape[1], config=ModelConfig(name="toy"),
            generators=[torch.Generator() for _ in range(A.shape[0])], dtype=torch.float64,
        )
        self.A, self.B, self.epistemic_fn = A, B, epistemic_fn
        self.calls = 0

    def fit(self, inputs, targets):
        return FitReport(np.zeros(self.n_seeds), np.zeros(self.n_seeds), np.zeros(self.n_seeds))

    def predict(self, inputs, *, variance=True):
        self.calls += 1
        s, a = inputs[..., : self.out_dim], inputs[..., self.out_dim :]
        mean = s @ self.A + a @ self.B
        epistemic = self.epistemic_fn(s, a) if (variance and self.epistemic_fn is not None) else None
        return Prediction(mean, epistemic, None)


def integrator(n_seeds=1, dim=1):
    """s' = s + a."""
    return LinearModel(torch.zeros(n_seeds, dim, dim), torch.eye(dim).expand(n_seeds, dim, dim))


def planner_for(task, model, *, n, h, k=3, seed0=0):
    gens = [s.planner for s in seed_streams(range(seed0, seed0 + model.n_seeds))]
    return RandomShooting(task, model, PlannerConfig(n_sequences=n, horizon=h, n_runners_up=k), gens)


# ---------------------------------------------------------------------------------------------------------------
# Random shooting picks the known best first action


def test_picks_best_first_action_through_the_dynamics():
    # s' = s + a, r = −s²: from s0 = 0.7 with H = 2, J = −s0² − (s0 + a0)², so the best first action is −0.7.
    task = ToyTask(1, [-1.0], [1.0], lambda obs, act: -(obs[..., 0] ** 2))
    model = integrator()
    plan = planner_for(task, model, n=4000, h=2)(torch.tensor([[0.7]], dtype=torch.float64))
    a0 = plan.actions[0, 0, 0]
    assert abs(a0 + 0.7) < 0.01  # sampling resolution: ~4000 draws over a width of 2
    assert plan.predicted[0, 0, 0] == pytest.approx(0.7 + a0)
    assert plan.planned_return[0] == pytest.approx(-(0.7**2) - (0.7 + a0) ** 2)


def test_picks_best_action_of_the_reward():
    # The reward prefers a = (0.3, −0.5) whatever the state; H = 1 isolates the first action.
    target = torch.tensor([0.3, -0.5], dtype=torch.float64)
    task = ToyTask(2, [-1.0, -1.0], [1.0, 1.0], lambda obs, act: -((act - target) ** 2).sum(-1))
    model = integrator(n_seeds=3, dim=2)
    plan = planner_for(task, model, n=20000, h=1)(torch.zeros(3, 2, dtype=torch.float64))
    np.testing.assert_allclose(plan.actions[:, 0], np.tile(target.numpy(), (3, 1)), atol=0.03)
    # runners-up are sorted below the best
    assert (plan.candidate_returns <= plan.planned_return[:, None]).all()
    assert (np.diff(plan.candidate_returns, axis=1) <= 0).all()


def test_actions_stay_in_the_box_and_cover_it():
    task = ToyTask(1, [-2.0, 0.5], [2.0, 1.5], lambda obs, act: obs[..., 0] * 0)
    model = LinearModel(torch.zeros(2, 1, 1), torch.zeros(2, 2, 1))
    actions = planner_for(task, model, n=5000, h=3).sample()
    assert actions.shape == (2, 5000, 3, 2) and actions.dtype == torch.float64
    low, high = actions.amin(dim=(0, 1, 2)), actions.amax(dim=(0, 1, 2))
    np.testing.assert_allclose(low, [-2.0, 0.5], atol=0.01)
    np.testing.assert_allclose(high, [2.0, 1.5], atol=0.01)


# ---------------------------------------------------------------------------------------------------------------
# The vectorised planner equals a plain Python loop


def test_vectorised_planner_equals_python_loop():
    s_count, n, h, obs_dim, act_dim, k = 2, 7, 4, 2, 2, 3
    rng = np.random.default_rng(0)
    A, B = rng.normal(size=(s_count, obs_dim, obs_dim)) * 0.3, rng.normal(size=(s_count, act_dim, obs_dim))
    weights = np.array([1.0, -0.5])

    def reward(obs, act):  # works on tensors of any leading shape
        return -(obs**2) @ torch.as_tensor(weights) - 0.1 * (act**2).sum(-1) + torch.sin(obs[..., 0])

    task = ToyTask(obs_dim, [-1.0, -2.0], [1.0, 0.5], reward)
    model = LinearModel(A, B, epistemic_fn=lambda s, a: s**2 + a.sum(-1, keepdim=True) ** 2)
    planner = planner_for(task, model, n=n, h=h, k=k, seed0=5)
    obs = torch.tensor(rng.normal(size=(s_count, obs_dim)))
    states = [g.get_state() for g in planner.generators]
    plan = planner(obs)

    low, high = task.act_low, task.act_high
    for seed in range(s_count):
        g = torch.Generator()
        g.set_state(states[seed])
        u = torch.rand((n, h, act_dim), generator=g, dtype=torch.float64).numpy()
        actions = low + (high - low) * u
        returns, trajectories = [], []
        for i in range(n):
            s = obs[seed].numpy().copy()
            total, trajectory = 0.0, []
            for t in range(h):
                a = actions[i, t]
                total += float(reward(torch.tensor(s), torch.tensor(a)))
                s = s + s @ A[seed] + a @ B[seed]
                trajectory.append(s.copy())
            returns.append(total)
            trajectories.append(trajectory)
        order = sorted(range(n), key=lambda i: -returns[i])
        best, runners = order[0], order[1 : k + 1]
        np.testing.assert_allclose(plan.actions[seed], actions[best], rtol=1e-12)
        np.testing.assert_allclose(plan.predicted[seed], np.array(trajectories[best]), rtol=1e-12)
        assert plan.planned_return[seed] == pytest.approx(returns[best], rel=1e-12)
        np.testing.assert_allclose(plan.candidate_actions[seed], actions[runners], rtol=1e-12)
        np.testing.assert_allclose(plan.candidate_predicted[seed], np.array([trajectories[i] for i in runners]), rtol=1e-12)
        np.testing.assert_allclose(plan.candidate_returns[seed], [returns[i] for i in runners], rtol=1e-12)
        # epistemic along the chosen sequence: the model's variance at each state the plan believed in
        s = obs[seed].numpy()
        for t in range(h):
            a = actions[best, t]
            expected = s**2 + a.sum() ** 2
            np.testing.assert_allclose(plan.epistemic[seed, t], expected, rtol=1e-12)
            s = np.array(trajectories[best][t])


def test_score_uses_current_observation_then_predictions():
    task = ToyTask(1, [-1.0], [1.0], lambda obs, act: obs[..., 0] + 10 * act[..., 0])
    obs = torch.tensor([[1.0]], dtype=torch.float64)
    actions = torch.tensor([[[[0.1], [0.2], [0.3]]]], dtype=torch.float64)
    predicted = torch.tensor([[[[2.0], [3.0], [100.0]]]], dtype=torch.float64)
    # r(s0=1, 0.1) + r(2, 0.2) + r(3, 0.3); the state after the last action is not scored
    assert score(task, obs, actions, predicted).item() == pytest.approx(1 + 1 + 2 + 2 + 3 + 3)


def test_plan_without_epistemic_and_without_uncertainty():
    task = ToyTask(1, [-1.0], [1.0], lambda obs, act: -(obs[..., 0] ** 2))
    model = integrator(n_seeds=2)
    planner = planner_for(task, model, n=10, h=3, k=2)
    plan = planner(torch.zeros(2, 1, dtype=torch.float64))
    assert plan.epistemic is None
    assert plan.actions.shape == (2, 3, 1) and plan.predicted.shape == (2, 3, 1)
    assert plan.candidate_actions.shape == (2, 2, 3, 1) and plan.candidate_returns.shape == (2, 2)
    model.calls = 0
    planner(torch.zeros(2, 1, dtype=torch.float64), uncertainty=False)
    assert model.calls == 3  # H mean predictions, nothing more


# ---------------------------------------------------------------------------------------------------------------
# Exploration


def test_information_gain_picks_largest_summed_epistemic_variance():
    # stub uncertainty: variance per output dimension = (a − c_k)² for a seed-specific centre c_k, in 2 outputs
    centres = torch.tensor([[0.9], [-0.4], [0.0]], dtype=torch.float64)

    def epistemic_fn(s, a):
        d = (a - centres[:, None, :]) ** 2
        return torch.cat([d, 2 * d + s[..., :1] * 0], dim=-1)

    model = LinearModel(torch.zeros(3, 2, 2), torch.zeros(3, 1, 2), epistemic_fn=epistemic_fn)
    candidates = torch.rand(3, 50, 1, dtype=torch.float64, generator=torch.Generator().manual_seed(1)) * 2 - 1
    chosen = information_gain(model, torch.zeros(3, 2, dtype=torch.float64), candidates)
    for k in range(3):
        summed = [3 * float((c - centres[k]) ** 2) for c in candidates[k, :, 0]]
        assert chosen[k, 0] == candidates[k, int(np.argmax(summed)), 0]


def test_model_without_epistemic_explores_uniformly():
    model = integrator(n_seeds=2)
    candidates = torch.rand(2, 50, 1, dtype=torch.float64)
    assert torch.equal(information_gain(model, torch.zeros(2, 1, dtype=torch.float64), candidates), candidates[:, 0])

    class NoPredict(LinearModel):  # like the oracle: predicts only from the physics state, through imagine
        predicts_from_state = True

        def predict(self, inputs, *, variance=True):
            raise AssertionError("information gain asked a model that predicts from the state for its variance")

    model = NoPredict(torch.zeros(2, 1, 1), torch.eye(1).expand(2, 1, 1))
    assert torch.equal(information_gain(model, torch.zeros(2, 1, dtype=torch.float64), candidates), candidates[:, 0])


def test_epsilon_is_one_in_the_first_episode_then_the_papers():
    config = PlannerConfig()
    assert epsilon(0, config) == 1.0
    assert [epsilon(e, config) for e in (1, 2, 49)] == [0.01, 0.01, 0.01]

    task = ToyTask(1, [-1.0], [1.0], lambda obs, act: obs[..., 0])
    streams = seed_streams(range(4))
    explorer = Explorer(task, integrator(n_seeds=4), config, [s.coin for s in streams], [s.candidates for s in streams])
    assert all(explorer.coin(0).all() for _ in range(100))
    draws = np.stack([explorer.coin(1) for _ in range(5000)])
    rate = draws.mean()
    assert abs(rate - 0.01) < 4 * math.sqrt(0.01 * 0.99 / draws.size)  # 4 standard errors
    assert draws.any(axis=0).all()  # every seed explores sometimes, each on its own coin
    assert not (draws == draws[:, :1]).all()


def test_explorer_actions_lie_in_the_box():
    task = ToyTask(2, [-1.0, 0.0], [1.0, 3.0], lambda obs, act: obs[..., 0])
    streams = seed_streams(range(2))
    explorer = Explorer(
        task, integrator(n_seeds=2, dim=2), PlannerConfig(), [s.coin for s in streams], [s.candidates for s in streams]
    )
    candidates = explorer.candidates()
    assert candidates.shape == (2, 50, 2)
    assert (candidates >= torch.tensor([-1.0, 0.0])).all() and (candidates <= torch.tensor([1.0, 3.0])).all()
    assert explorer.random_action().shape == (2, 2)


# ---------------------------------------------------------------------------------------------------------------
# Per-seed streams


def test_seed_streams_depend_on_the_seed_alone():
    alone = SeedStreams.from_seed(3)
    beside = seed_streams([0, 1, 2, 3, 4])[3]
    assert alone.reset.random() == beside.reset.random()
    assert alone.coin.random() == beside.coin.random()
    for name in ("candidates", "planner", "model"):
        a, b = getattr(alone, name), getattr(beside, name)
        assert torch.equal(torch.rand(5, generator=a), torch.rand(5, generator=b))
    # and the purposes are distinct streams
    fresh = SeedStreams.from_seed(3)
    draws = [torch.rand(3, generator=getattr(fresh, n)) for n in ("candidates", "planner", "model")]
    assert not torch.equal(draws[0], draws[1]) and not torch.equal(draws[1], draws[2])


def test_uniform_rows_equal_single_seed_draws():
    low, high = torch.tensor([-1.0, 0.0]), torch.tensor([1.0, 2.0])
    batched = uniform([s.planner for s in seed_streams([0, 1, 2])], (4, 2), low, high)
    alone = uniform([SeedStreams.from_seed(2).planner], (4, 2), low, high)
    assert torch.equal(batched[2], alone[0])


def test_explorer_asks_the_model_only_when_a_seed_explores_and_rolls_back_the_others_streams():
    class Noisy(LinearModel):  # draws from each seed's generator in every predict, like MC dropout's masks
        def predict(self, inputs, *, variance=True):
            self.calls += 1
            noise = torch.stack([torch.rand(inputs.shape[1], 1, generator=g, dtype=torch.float64) for g in self.generators])
            return Prediction(inputs[..., :1] * 0, noise if variance else None, None)

    task = ToyTask(1, [-1.0], [1.0], lambda obs, act: obs[..., 0])
    model = Noisy(torch.zeros(3, 1, 1), torch.zeros(3, 1, 1))
    streams = seed_streams(range(3))
    explorer = Explorer(task, model, PlannerConfig(), [s.coin for s in streams], [s.candidates for s in streams])
    obs = torch.zeros(3, 1, dtype=torch.float64)
    assert explorer(obs, np.zeros(3, dtype=bool)) is None and model.calls == 0
    before = [g.get_state() for g in model.generators]
    action = explorer(obs, np.array([False, True, False]))
    assert action.shape == (3, 1) and model.calls == 1
    after = [g.get_state() for g in model.generators]
    assert torch.equal(before[0], after[0]) and torch.equal(before[2], after[2])
    assert not torch.equal(before[1], after[1])
