"""Every registered planner's contract (the plan lies in the action box; seed k plans alone as beside others, call
after call; the model calls it says it makes), plugins by `module:Class`, and CEM against random shooting."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mbrl_mujoco.cli import main as cli_main
from mbrl_mujoco.config import PlannerConfig
from mbrl_mujoco.profiles import resolve_config
from mbrl_mujoco.events import Plan
from mbrl_mujoco.loop import build_model
from mbrl_mujoco.planning import Planner, planner_class, planner_names
from mbrl_mujoco.planning.base import best, score
from mbrl_mujoco.seeding import seed_streams, uniform
from mbrl_mujoco.sim import make_sim
from mbrl_mujoco.tasks import get_task
from test_planning import ToyTask, integrator


class FirstOfTwo(Planner):
    """A plugin planner in a few lines: two uniform sequences per seed, the better one."""

    def __call__(self, obs, *, uncertainty=True) -> Plan:
        actions = uniform(self.generators, (2, self.config.horizon, self.task.act_dim), self.low, self.high)
        predicted = self.model.imagine(obs, actions)
        return self.plan_of(obs, *best(1, actions, predicted, score(self.task, obs, actions, predicted)),
                            uncertainty=uncertainty)


PLANNERS = [*planner_names(), "test_planners:FirstOfTwo"]
CONFIG = PlannerConfig(n_sequences=40, horizon=6, n_runners_up=2)


def _pendulum(seeds, planner: str, **overrides):
    """The oracle pendulum in float64 at the first state of `seeds`: (task, model, planner, obs)."""
    settings = {"planner.name": planner, "dtype": "float64", **overrides}
    config = resolve_config("pendulum", "oracle", profile="quick", seeds=seeds, overrides=settings)
    task = get_task("pendulum", **config.task_options)
    streams = seed_streams(config.seeds)
    with make_sim(task, len(seeds), config.backend) as sim:
        obs = sim.reset([s.reset for s in streams])
        model = build_model(config, task, [s.model for s in streams])
        model.observe_state(sim.get_state())
    plan = planner_class(planner)(task, model, config.planner, [s.planner for s in streams])
    return task, model, plan, torch.as_tensor(obs)


@pytest.mark.parametrize("name", PLANNERS)
def test_the_plan_lies_in_the_action_box(name):
    task = ToyTask(2, [-0.5, -2.0], [1.0, 0.25], lambda obs, act: -(obs - 3).square().sum(-1))
    model = integrator(n_seeds=3, dim=2)
    planner = planner_class(name)(task, model, CONFIG, [s.planner for s in seed_streams(range(3))])
    for _ in range(3):  # warm starts too
        plan = planner(torch.zeros(3, 2, dtype=torch.float64))
        assert plan.actions.shape == (3, CONFIG.horizon, 2) and plan.predicted.shape == (3, CONFIG.horizon, 2)
        for actions in (plan.actions, plan.candidate_actions):
            assert (actions >= task.act_low).all() and (actions <= task.act_high).all()
        assert plan.planned_return.shape == (3,) and plan.candidate_returns.shape[0] == 3


@pytest.mark.parametrize("name", PLANNERS)
def test_a_seed_plans_alone_as_beside_others_call_after_call(name):
    """Batched equals separate: seed 2 of seeds 0–3 and seed 2 alone, three plans in a row (CEM warm-starts)."""
    overrides = {"planner.n_sequences": "30", "planner.horizon": "5"}
    *_, together, obs = _pendulum([0, 1, 2, 3], name, **overrides)
    *_, alone, obs_alone = _pendulum([2], name, **overrides)
    torch.testing.assert_close(obs[2:3], obs_alone, rtol=0, atol=0)
    for _ in range(3):
        both, single = together(obs), alone(obs_alone)
        for field in ("actions", "predicted", "planned_return", "candidate_actions", "candidate_returns"):
            np.testing.assert_array_equal(getattr(both, field)[2], getattr(single, field)[0], err_msg=field)


@pytest.mark.parametrize("name", planner_names())
def test_model_calls_are_the_sequences_imagined(name):
    task = ToyTask(1, [-1.0], [1.0], lambda obs, act: -obs[..., 0].abs())
    model = integrator(n_seeds=2)
    planner = planner_class(name)(task, model, PlannerConfig(n_sequences=52, horizon=4), [torch.Generator()] * 2)
    imagined = []
    imagine = model.imagine
    model.imagine = lambda obs, actions: imagined.append(actions.shape[1]) or imagine(obs, actions)
    planner(torch.zeros(2, 1, dtype=torch.float64), uncertainty=False)
    assert sum(imagined) == planner.model_calls <= 52 + 1


def test_cem_plans_at_least_as_well_as_random_shooting_at_equal_model_calls():
    """The oracle pendulum at the paper's N = 500, H = 20, from eight seeds' first states: CEM's plan (its final
    mean, after the elite refits) predicts at least the return of random shooting's best of 500."""
    seeds = list(range(8))
    overrides = {"planner.n_sequences": "500", "planner.horizon": "20"}
    rs, cem = (_pendulum(seeds, name, **overrides) for name in ("random_shooting", "cem"))
    assert cem[2].model_calls == rs[2].model_calls + 1  # the final mean, imagined once to show its plan
    rs_plan, cem_plan = rs[2](rs[3], uncertainty=False), cem[2](cem[3], uncertainty=False)
    assert (cem_plan.planned_return >= rs_plan.planned_return).all(), (cem_plan.planned_return, rs_plan.planned_return)


def test_cem_refits_to_its_elites():
    """On a bowl around a = 0.6 the sampling mean moves from the box's middle to the optimum, and the variance
    shrinks, iteration by iteration; `reset` forgets the last solution."""
    task = ToyTask(1, [-1.0], [1.0], lambda obs, act: -(act[..., 0] - 0.6).square())
    cem = planner_class("cem")(task, integrator(n_seeds=1), PlannerConfig(n_sequences=200, horizon=1),
                               [torch.Generator().manual_seed(0)])
    seen = []
    sample = cem.sample
    cem.sample = lambda mean, var: seen.append((float(mean), float(var))) or sample(mean, var)
    plan = cem(torch.zeros(1, 1, dtype=torch.float64))
    means, variances = zip(*seen)
    assert means[0] == 0.0 and variances[0] == 0.25  # the middle of the box, (high − low)² / 16
    assert abs(plan.actions[0, 0, 0] - 0.6) < 0.02 and all(np.diff(variances) < 0)
    assert np.argmin(np.abs(np.array([*means, plan.actions[0, 0, 0]]) - 0.6)) >= len(means) - 1
    assert cem.last is not None
    cem.reset()
    assert cem.last is None


def test_planners_are_chosen_by_name_and_plugins_by_module_and_class(capsys):
    assert planner_names()[:2] == ("random_shooting", "cem")
    assert planner_class("test_planners:FirstOfTwo") is FirstOfTwo
    with pytest.raises(ValueError, match="unknown planner 'nope'; valid planners: random_shooting, cem"):
        planner_class("nope")
    with pytest.raises(ValueError, match="is not a subclass of mbrl_mujoco.planning.Planner"):
        planner_class("test_planning:ToyTask")
    with pytest.raises(ValueError, match="cannot be loaded"):
        planner_class("no_such_module:Planner")


@pytest.mark.parametrize("settings, message", [
    ({"planner.cem_alpha": "0.5"}, "planner random_shooting does not use the setting planner.cem_alpha; its own "
                                   "settings: none"),
    ({"planner.name": "cem", "planner.cem_iterations": "600"}, "cem_iterations must lie in [1, n_sequences = 500]"),
    ({"planner.name": "cem", "planner.n_runners_up": "100"}, "n_runners_up must be below CEM's population"),
    ({"planner.name": "cem", "planner.cem_plan": "median"}, "unknown planner.cem_plan 'median'; valid values: mean, best"),
    ({"planner.name": "annealing"}, "unknown planner 'annealing'"),
])
def test_bad_planner_settings_are_refused_by_name(settings, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]").replace("(", r"\(")):
        resolve_config("pendulum", "det_nn", profile="paper", seeds=[0], overrides=settings)


def test_cem_is_a_row_of_its_own_beside_random_shooting(tmp_path, capsys):
    db = tmp_path / "r.db"
    small = ["--env", "pendulum", "--model", "det_nn", "--profile", "quick", "--episodes", "2", "--n-seeds", "2",
             "--set", "planner.n_sequences=20", "--set", "planner.horizon=4", "--set", "episode_steps=30",
             "--no-progress", "--threads", "1", "--results", str(db)]
    assert cli_main(["run", *small]) == 0
    assert cli_main(["run", *small, "--planner", "cem"]) == 0
    capsys.readouterr()
    assert cli_main(["table", "--results", str(db)]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| Deterministic NN")]
    assert len(rows) >= 2 and any("cem" in row for row in rows) and not all("cem" in row for row in rows)
