"""mbrl-lib's side of benchmarks/vs_mbrllib.py: times `ModelEnv.evaluate_action_sequences`, answering in JSON lines.

Runs in mbrl-lib's own interpreter (see vs_mbrllib's docstring for how to install it), never in the project's:
vs_mbrllib starts it as `PEER_PYTHON -m benchmarks._mbrllib_peer --threads T` from the repository root and talks to
it over stdin/stdout, one JSON object per line. It imports mbrl, torch, numpy, gymnasium and benchmarks._common
(torch alone), so that both sides are timed by the same `timing`. Neither the package nor the tests import it.

    → {"n": 500, "horizon": 20, "configs": [{"key": "...", "obs_dim": 17, "act_dim": 6, "hidden": [250, 250, 250],
        "members": 5, "obs": [...]}, ...]}
    ← {"ready": true, "torch": "...", "mbrl": "...", "threads": 1, "layers": {"key": [[in, out], ...]}}
    → {"key": "...", "repeats": 5}                  (as many as wanted; end of input ends it)
    ← {"key": "...", "wall": seconds, "cpu": seconds}

The model of a config is the one the shared peer script (shared/peer/mbrllib_plan.py) builds: a `GaussianMLP` in a
`OneDTransitionRewardModel` with delta targets, no normalisation, that script's reward and a never-terminating
termination function; deterministic for one member, and for five members mbrl-lib's Gaussian ensemble averaged
over its members ("expectation" propagation, as our deterministic ensemble averages its members). One change makes
it Table 4's network: `num_layers` is the number of hidden layers, since mbrl-lib adds the output layer itself (that
script's `layers + 1` builds one hidden layer more than ours). The ensemble cannot be made deterministic: mbrl-lib
0.2.0's "expectation" propagation then fails (it averages a log-variance that is None), so theirs computes a
log-variance head beside the mean (outputs 2 × obs_dim) and draws a Gaussian sample per row and step.
"""

from __future__ import annotations

import argparse
import json
import sys

import gymnasium as gym
import mbrl
import mbrl.models as M
import numpy as np
import torch

from benchmarks._common import timing


class _Spaces:
    """The little of a gymnasium env that ModelEnv reads: its two spaces."""

    def __init__(self, obs_dim: int, act_dim: int):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,))
        self.action_space = gym.spaces.Box(-1, 1, (act_dim,))


def reward(act: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
    """mbrllib_plan.py's reward: a forward-speed-like coordinate (8 on half_cheetah, else 0) less 0.1·|a|²."""
    return (obs[:, 8:9] if obs.shape[1] > 8 else obs[:, :1]) - 0.1 * (act**2).sum(1, keepdim=True)


def never_done(act: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
    return torch.zeros(obs.shape[0], 1, dtype=torch.bool)


def evaluation(config: dict, n: int, horizon: int, seed: int):
    """`(evaluate, layer sizes)`: a call evaluating N fixed action sequences of H steps from the config's state."""
    hidden = config["hidden"]
    if len(set(hidden)) != 1:
        raise ValueError(f"mbrl-lib's GaussianMLP has one hidden width, got {hidden}")
    obs_dim, act_dim, members = config["obs_dim"], config["act_dim"], config["members"]
    net = M.GaussianMLP(obs_dim + act_dim, obs_dim, "cpu", num_layers=len(hidden), ensemble_size=members,
                        hid_size=hidden[0], deterministic=members == 1,
                        propagation_method="expectation" if members > 1 else None)
    dynamics = M.OneDTransitionRewardModel(net, target_is_delta=True, normalize=False, learned_rewards=False)
    generator = torch.Generator().manual_seed(seed)
    env = M.ModelEnv(_Spaces(obs_dim, act_dim), dynamics, never_done, reward, generator=generator)
    actions = torch.rand(n, horizon, act_dim, generator=generator) * 2 - 1
    state = np.asarray(config["obs"], dtype=np.float32)
    sizes = [list(m.weight.shape[-2:]) for m in net.modules() if isinstance(m, M.util.EnsembleLinearLayer)]
    return (lambda: env.evaluate_action_sequences(actions, state, 1)), sizes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--threads", type=int, required=True)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    setup = json.loads(sys.stdin.readline())
    evaluations, layers = {}, {}
    for config in setup["configs"]:
        evaluations[config["key"]], layers[config["key"]] = evaluation(config, setup["n"], setup["horizon"], args.seed)
    answer = {"ready": True, "torch": torch.__version__, "mbrl": mbrl.__version__,
              "threads": torch.get_num_threads(), "layers": layers}
    print(json.dumps(answer), flush=True)
    for line in sys.stdin:
        request = json.loads(line)
        with torch.no_grad():
            t = timing(evaluations[request["key"]], repeats=request["repeats"])
        print(json.dumps({"key": request["key"], "wall": t.wall, "cpu": t.cpu}), flush=True)


if __name__ == "__main__":
    main()
