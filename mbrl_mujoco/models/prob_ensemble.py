"""PETS's probabilistic ensemble: E MLPs with mean and log-variance heads, trained on the Gaussian NLL.

Chua, Calandra, McAllister & Levine 2018, "Deep Reinforcement Learning in a Handful of Trials using Probabilistic
Dynamics Models" (NeurIPS), §4 (the model) and §5 (TS-∞), and its reference code (github.com/kchua/handful-of-trials,
whose `PE` model is the class `BNN` of `dmbrl/modeling/models/BNN.py`). The paper we reproduce has no such model;
its authors' code names an option `probabilistic_ensemble`, but that option builds their anchored ensemble
(`ens_PNNs` in `models/PNN.py`: MSE and anchors, no variance head), so PETS's code is the source of every choice
below.

Each member's output layer has 2·out_dim units: a mean μ and a raw log-variance r per output. The log-variance is
kept between a learnt upper bound `max_logvar` and lower bound `min_logvar` per output by two softplus steps
(BNN.py, `_compile_outputs`), which keep a gradient where a clip would not:

    u = max_logvar − softplus(max_logvar − r),    log σ² = min_logvar + softplus(u − min_logvar)

so log σ² lies in [min_logvar, max_logvar + softplus(min_logvar − max_logvar)]: never below the lower bound, and at
most e^−10.5 ≈ 3e-5 above the upper one at the initial bounds. The bounds start at +0.5 and −10 and are trained
(BNN.py, `finalize`). The loss per member (BNN.py: `_compile_losses`, and the bound penalty in `finalize`) is

    mean over rows and outputs of [exp(−log σ²)(y − μ)² + log σ²]  +  0.01 · (Σ max_logvar − Σ min_logvar)

(no ½, no log 2π: constants that change no gradient). Early stopping monitors this objective on the validation rows,
as for every model here (PETS's code watched the held-out MSE instead).

Where we differ from PETS's code, and why:
- the bounds are per member, with the leading S·E axis of every other tensor (PETS shares one pair across the
  ensemble): each member's loss then depends on its own parameters only, which per-member early stopping and the
  batched training (training.py) rely on;
- all members train on the same rows, as the paper's ensembles do (PETS draws a bootstrap resample per member);
- ReLU layers of the profile's widths, no weight decay, and inputs standardised only under `standardize`, as for
  the other models here (PETS: swish, per-layer weight decay, always-standardised inputs).

Prediction: mean = the member mean of the means; epistemic = the population variance (over E) of the member means,
as the other ensembles; aleatoric = the member mean of σ². Planning (`config.pe_propagation`):
- 'mean' (default): the base class's `imagine`, the ensemble mean fed back, as every other model plans (DESIGN §2);
- 'ts_inf': PETS's TS-∞. Each of the N sequences follows one member, drawn per sequence (uniformly, independently)
  from the seed's generator at every plan, for the whole horizon, and is propagated by that member's *mean*: no
  aleatoric noise is sampled, and each sequence is one particle (PETS's MPC.py scores a sequence by 20 particles
  split evenly over the members, each sampling N(μ, σ²) at every step). It evaluates all E members on every
  state, as the mean does, so it costs the same.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from mbrl_mujoco.models.base import Prediction
from mbrl_mujoco.models.mlp import DeterministicEnsemble, _Ensemble

PROPAGATIONS = ("mean", "ts_inf")


class ProbabilisticEnsemble(_Ensemble):
    """PETS's probabilistic ensemble (Chua et al. 2018): E = config.members MLPs per seed with mean and log-variance
    heads and learnt log-variance bounds, trained on the Gaussian NLL.

    Epistemic = variance of the member means, aleatoric = mean of the member variances; plans on the ensemble mean,
    or by TS-∞ under pe_propagation 'ts_inf'. `init` picks the initial weights as for the deterministic ensemble;
    both heads have biases. `max_logvar`, `min_logvar` `(S·E × 1 × out)` are the learnt bounds, the last two of
    `parameters()`."""

    settings = ("hidden", "members", "standardize", "init", "pe_propagation", "train")
    paper_hidden = DeterministicEnsemble.paper_hidden
    """Not in the paper, nor in its authors' code (their option `probabilistic_ensemble` builds the anchored
    ensemble, models/PNN.py): it takes the deterministic ensemble's widths, the same networks with a variance head,
    so that the two differ only in the loss."""

    heads = 2
    state_attributes = (*_Ensemble.state_attributes, "max_logvar", "min_logvar")
    MAX_LOGVAR_INIT = 0.5
    MIN_LOGVAR_INIT = -10.0
    BOUND_PENALTY = 0.01

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        if self.config.pe_propagation not in PROPAGATIONS:
            raise ValueError(f"unknown model.pe_propagation {self.config.pe_propagation!r}; "
                             f"valid values: {', '.join(PROPAGATIONS)}")
        shape = (self.n_seeds * self.members, 1, self.out_dim)
        options = dict(device=self.device, dtype=self.dtype, requires_grad=True)
        self.max_logvar = torch.full(shape, self.MAX_LOGVAR_INIT, **options)
        self.min_logvar = torch.full(shape, self.MIN_LOGVAR_INIT, **options)

    def parameters(self) -> list[torch.Tensor]:
        return [*super().parameters(), self.max_logvar, self.min_logvar]

    def heads_of(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Every member's mean and raw (unbounded) log-variance `(S·E × B × out)` for standardised `x (S × B × in)`
        or `x (S·E × B × in)` (see `forward`)."""
        out = self.forward(x)
        return out[..., : self.out_dim], out[..., self.out_dim :]

    def bounded(self, raw: torch.Tensor) -> torch.Tensor:
        """The log-variance `(S·E × B × out)` of the raw head output, softly kept within each member's learnt bounds."""
        upper = self.max_logvar - F.softplus(self.max_logvar - raw)
        return self.min_logvar + F.softplus(upper - self.min_logvar)

    def bound_penalty(self) -> torch.Tensor:
        """0.01 · (Σ max_logvar − Σ min_logvar) per member `(S·E,)`: pulls the upper bound down and the lower one up,
        so that they close in on the log-variances the data need."""
        return self.BOUND_PENALTY * (self.max_logvar.flatten(1).sum(dim=1) - self.min_logvar.flatten(1).sum(dim=1))

    def objective(self, x: torch.Tensor, y: torch.Tensor, live: torch.Tensor) -> torch.Tensor:
        """Gaussian NLL averaged over rows and outputs, plus the bound penalty, per member `(S·E,)`; `x`, `y` are
        `(S × b × …)` (shared by a seed's members) or `(S·E × b × …)` (each member its own rows)."""
        mean, raw = self.heads_of(x)
        log_var = self.bounded(raw)
        if y.shape[0] == self.n_seeds:
            y = y.unsqueeze(1).expand(-1, self.members, -1, -1).reshape(mean.shape)
        nll = torch.exp(-log_var) * (y - mean).square() + log_var
        return nll.mean(dim=(1, 2)) + self.bound_penalty()

    def predict_standardized(self, x: torch.Tensor, *, variance: bool) -> Prediction:
        mean, raw = self.heads_of(x)
        per_member = (self.n_seeds, self.members, x.shape[1], self.out_dim)
        means = mean.reshape(per_member)
        if not variance:
            return Prediction(means.mean(dim=1), None, None)
        aleatoric = self.bounded(raw).exp().view(per_member).mean(dim=1)
        return Prediction(means.mean(dim=1), means.var(dim=1, correction=0), aleatoric)

    def member_predictions(self, inputs: torch.Tensor, *, variance: bool = False):
        """Each member's mean `(S × E × B × out)` in the data's units for `inputs (S × B × in)`; with `variance`, the
        pair (means, variances σ²) (diagnostics, tests and TS-∞)."""
        self.check_queries(inputs)
        x = inputs.to(device=self.device, dtype=self.dtype)
        per_member = (self.n_seeds, self.members, x.shape[1], self.out_dim)
        with torch.no_grad():
            if self.scalers is not None:
                x = self.scalers[0].encode(x)
            mean, raw = self.heads_of(x)
            means = mean.reshape(per_member)
            var = self.bounded(raw).exp().view(per_member) if variance else None
            if self.scalers is not None:
                y_scaler = self.scalers[1]
                means = y_scaler.decode(means.flatten(1, 2)).view(per_member)
                var = None if var is None else y_scaler.decode_variance(var.flatten(1, 2)).view(per_member)
        return (means, var) if variance else means

    def imagine(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Predicted observations `(S × N × H × obs_dim)` along `actions (S × N × H × act_dim)` from `obs (S × obs_dim)`:
        the ensemble mean fed back (pe_propagation 'mean'), or each sequence its own member's mean (TS-∞)."""
        if self.config.pe_propagation == "mean":
            return super().imagine(obs, actions)
        return self.imagine_ts_inf(obs, actions)

    def draw_members(self, n: int) -> torch.Tensor:
        """The member each of `n` sequences follows, `(S × n)` long, uniform over E, seed k's from its own generator."""
        draws = [torch.randint(self.members, (n,), generator=g, device=g.device) for g in self.generators]
        return torch.stack(draws).to(self.device)

    def imagine_ts_inf(self, obs: torch.Tensor, actions: torch.Tensor, members: torch.Tensor | None = None) -> torch.Tensor:
        """TS-∞ rollouts `(S × N × H × obs_dim)`: sequence n of seed s propagated by member `members[s, n]`'s mean;
        `members (S × N)` is drawn now (`draw_members`) unless given."""
        self.check_rollout(obs, actions)
        n, horizon = actions.shape[1], actions.shape[2]
        members = self.draw_members(n) if members is None else members
        pick = members.to(self.device)[:, None, :, None].expand(-1, 1, -1, self.out_dim)
        state = obs[:, None, :].expand(-1, n, -1)
        predicted = []
        for t in range(horizon):
            means = self.member_predictions(torch.cat([state, actions[:, :, t]], dim=-1))
            state = state + means.gather(1, pick).squeeze(1)
            predicted.append(state)
        return torch.stack(predicted, dim=2)
