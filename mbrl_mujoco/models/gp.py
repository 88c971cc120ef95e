"""Exact Gaussian-process dynamics model: Matérn-5/2 ARD GPs on every output dimension, batched over seeds.

Plain torch rather than gpytorch, because the model is a handful of batched linear-algebra calls and planning needs
two things gpytorch's exact-prediction path does not give directly: the posterior mean as one cross-kernel and one
matrix product against a cached α = K⁻¹Y (no solve, no prediction-strategy caching to invalidate), and an exact
Cholesky at N = 2000 (gpytorch switches to conjugate gradients above `max_cholesky_size` = 800 by default). The
outputs are independent GPs given their hyperparameters (a joint multitask covariance would be a dense (N·out)²
matrix, 34,000² at 2000 × 17); every seed's kernels form one flat batch of G independent kernel matrices.

Kernel, in normalised coordinates x̃ = x / ℓ (ℓ ∈ ℝ^in, one lengthscale per input dimension) and r = √5 ‖x̃ − z̃‖:

    k(x, z) = σ_f² (1 + r + r²/3) exp(−r)

Kernels per seed (`config.gp_kernel`; K below is the number of kernels per seed, G = S·K):

- "shared" (the authors' code: GPflow's `GPR` with one `Matern52` kernel on the multi-output Y): K = 1. One ℓ,
  σ_f² and noise variance per seed for all output dimensions, so one kernel matrix, one Cholesky factor and
  α = K⁻¹Y of shape (N × out); at prediction one cross-kernel per seed gives every output's mean (cross-kernel @ α),
  and one latent posterior variance, the same for all outputs before each is scaled by its target scale. The
  posterior mean thus costs out_dim times fewer Matérn entries than "per_output".
- "per_output" (our earlier reading): K = out_dim. One ℓ, σ_f² and noise variance per seed and output dimension,
  each output its own kernel matrix, factor and α (N × 1).

Two settings (`config.gp_mode`):

- "faithful" (the paper's authors' code, never fitted): ℓ drawn once at construction as 1 − U[0, 1), so in (0, 1],
  from the seed's generator (one draw of `in` values per seed under "shared", of `out × in` under "per_output"),
  kept across episodes; σ_f² = 1; noise variance 1e-3; zero prior mean. Data normalisation, recomputed at every fit
  on the seed's buffer (`config.gp_normalize`):
  - "mean_std" (the authors' code): X ← (X − m_X) / s_X with one scalar mean m_X and one scalar population std s_X
    (ddof 0, numpy's `X.std()`) over the seed's whole (N × in) input matrix, and Y likewise with its own scalars
    (an s of 0 is replaced by 1). Predictions are mapped back as mean · s_Y + m_Y and variances · s_Y². (The
    authors' `predict` multiplies the variance by s_Y, not s_Y²: that differs from the correct variance by the
    factor s_Y, a constant per seed and fit, so it scales the information-gain score without moving its argmax;
    we return the correct variance.)
  - "max_abs" (our earlier reading): inputs divided by one scalar, their largest |value| in the seed's buffer, and
    targets likewise by theirs (so both lie in [−1, 1], the scale the (0, 1] lengthscales refer to); no shift, so
    the zero prior mean is zero in the data's units.
  With `config.standardize` either is replaced by per-dimension standardisation.
- "fitted": type-II maximum likelihood of ℓ, σ_f² and the noise variance per kernel (all through logs;
  noise ≥ 1e-6), inputs and targets standardised per dimension. Under "shared" the objective is the marginal
  likelihood summed over the output dimensions (one factorisation per seed serves them all); under "per_output"
  each output's own. Each fit runs `config.gp_fit_iters` Adam steps (lr 0.05, moments restarted) with analytic
  gradients, warm-started from the previous fit's hyperparameters, on a random subset of at most `fit_points`
  training points per seed (an exact marginal-likelihood step over all 2000 points of half_cheetah takes seconds
  per seed even analytically; the posterior then uses every point).

Precision: kernel matrices, their Cholesky factors and α are float64 whatever the model's dtype (with noise 1e-3
the kernel matrix's condition number reaches ~10⁶, too close to float32's 1e-7 resolution). At prediction the
squared distances are float64 too (a float32 matmul-form distance loses whole units of r² when a lengthscale is
~1e-3); the Matérn terms and the product with α run in the model's dtype; variances go through the float64 factor.
Under "shared" the cross-kernel's r is clamped at 87 (`CROSS_KERNEL_R_MAX`: entries beyond are ~1e-35 either way,
and float32's exp is ~50× slower past ≈ 87.3); "per_output" computes them exactly, as it always has.
"""

from __future__ import annotations

import math
import warnings
from typing import Iterator

import numpy as np
import torch

from mbrl_mujoco.config import CHOICES, GP_MODES
from mbrl_mujoco.models.base import DynamicsModel, FitReport, ModelDiverged, Prediction, check_fits
from mbrl_mujoco.models.standardize import Standardizer

FAITHFUL_NOISE = 1e-3
"""Noise variance of the faithful GP, in normalised target units."""
NOISE_FLOOR = 1e-6
"""Smallest noise variance the fitted GP may learn (normalised units): keeps K + σ_n²I factorable."""
JITTERS = (1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2)
"""Diagonal jitter (× σ_f²) tried in turn on a GP whose kernel matrix fails to factor; beyond the last: diverged."""
LEARNING_RATE = 0.05
"""Adam step on the log hyperparameters of the fitted GP."""
FIT_POINTS = 500
"""Default size of the per-seed random subset on which the fitted GP's marginal likelihood is optimised."""

# Cross-kernel entries per block at prediction. On a CPU a block of 2**17 (a 65 × 2000 slab of one GP: 1 MiB in
# float64, with its float32 copies about 2.5 MiB) stays in cache through the six elementwise passes of the Matérn
# terms, which is what bounds the posterior mean's time; a GPU wants the whole batch in one call.
_BLOCK_ELEMENTS = {"cpu": 2**17, "cuda": 2**28}
_FIT_BLOCK_ELEMENTS = 2**23
"""Kernel-matrix elements per block while factorising (64 MiB in float64), bounding the fit's peak memory."""
CROSS_KERNEL_R_MAX = 87.0
"""Under the shared kernel, prediction's cross-kernel clamps r at this value. torch's float32 exp drops to a path
about 50× slower per element for arguments above ≈ 87.34 (where e^r nears float32's overflow; float64's is near
709), which the mean_std scale with lengthscales ≤ 1 reaches for a large share of entries (about half at
pendulum's sizes on unit-variance data). The clamp sets every entry beyond the cut to c(87) =
(1 + 87 + 87²/3) e⁻⁸⁷ ≈ 4.3e-35 instead of its smaller true value: an absolute error below 4.3e-35 · Σ|α| on
the mean. The per_output kernel keeps the exact tail (its quotient by an overflowed e^r is 0), bit for bit as
before."""


class GaussianProcess(DynamicsModel):
    """Exact GPs (Matérn-5/2, ARD) on every seed's out_dim outputs: K kernels per seed, K = 1 under
    `config.gp_kernel = "shared"` (one kernel for all outputs), K = out_dim under "per_output" (one per output).

    `predict` returns the posterior mean, `epistemic` = the posterior variance of the latent function, and
    `aleatoric` = the likelihood's noise variance (fixed 1e-3 or learnt), both in the targets' units; with
    `variance=False` only the mean is computed (epistemic and aleatoric are None).

    Hyperparameters are `(S × K × in)` lengthscales and `(S × K)` signal and noise variances. After `fit`, the
    model keeps only what prediction needs: the scaled training inputs, α = K⁻¹Y (`N × out` per shared kernel,
    `N × 1` per output's kernel), and the float64 Cholesky factor L of each kernel matrix for the variance;
    a pickle leaves these out and keeps the data they were built from, and unpickling rebuilds them.
    `jitter` `(S × K)` records the diagonal jitter the last factorisation needed (0 where none).
    """

    settings = ("standardize", "gp_mode", "gp_fit_iters", "gp_kernel", "gp_normalize")

    def __init__(self, *, fit_points: int = FIT_POINTS, **kwargs):
        """`kwargs` as DynamicsModel's; `fit_points` bounds the rows the fitted mode's likelihood is optimised on."""
        super().__init__(**kwargs)
        config, in_dim, out_dim = self.config, self.in_dim, self.out_dim
        if config.gp_mode not in GP_MODES:
            raise ValueError(f"unknown gp_mode {config.gp_mode!r}; valid modes: {', '.join(GP_MODES)}")
        for key, value in (("model.gp_kernel", config.gp_kernel), ("model.gp_normalize", config.gp_normalize)):
            if value not in CHOICES[key]:
                raise ValueError(f"unknown {key[6:]} {value!r}; valid values: {', '.join(CHOICES[key])}")
        if config.gp_mode == "fitted" and config.gp_fit_iters < 1:
            raise ValueError(f"gp_fit_iters must be at least 1, got {config.gp_fit_iters}")
        if fit_points < 1:
            raise ValueError(f"fit_points must be at least 1, got {fit_points}")
        if self.n_seeds < 1:
            raise ValueError("generators must hold one torch.Generator per seed (at least one)")
        self.fitted_mode = config.gp_mode == "fitted"
        self.shared_kernel = config.gp_kernel == "shared"
        self.n_kernels = 1 if self.shared_kernel else out_dim  # K, the kernels per seed
        self.fit_points = fit_points
        shape = (self.n_seeds, self.n_kernels)
        f64 = dict(device=self.device, dtype=torch.float64)
        if self.fitted_mode:
            # Standardised inputs: a typical pair of points is √(2·in_dim) apart, so ℓ = √in_dim starts every
            # dimension relevant without making all points look alike.
            self.log_lengthscale = torch.full((*shape, in_dim), 0.5 * math.log(in_dim), **f64)
            self.log_signal = torch.zeros(shape, **f64)
            self.log_noise = torch.full(shape, math.log(1e-2), **f64)
        else:
            # 1 − U[0, 1) lies in (0, 1]: a lengthscale of exactly 0 is impossible. K × in draws per seed: the
            # shared kernel's `in` values, or out × in.
            draws = [1 - torch.rand(shape[1:] + (in_dim,), generator=g, device=g.device, dtype=torch.float64)
                     for g in self.generators]
            self.log_lengthscale = torch.stack(draws).to(self.device).log()
            self.log_signal = torch.zeros(shape, **f64)
            self.log_noise = torch.full(shape, math.log(FAITHFUL_NOISE), **f64)
        self.jitter = torch.zeros(shape, **f64)
        self._posterior: dict[str, torch.Tensor] | None = None
        self._data: tuple[torch.Tensor, torch.Tensor] | None = None  # what the posterior was conditioned on

    # ------------------------------------------------------------------------------------------------ hyperparameters

    @property
    def lengthscale(self) -> torch.Tensor:
        """ARD lengthscales `(S × K × in)` in normalised input units (K = 1 shared, out_dim per output)."""
        return self.log_lengthscale.exp()

    @property
    def signal_variance(self) -> torch.Tensor:
        """σ_f² `(S × K)` in normalised target units."""
        return self.log_signal.exp()

    @property
    def noise_variance(self) -> torch.Tensor:
        """Likelihood noise variance `(S × K)` in normalised target units (see `predict` for the data's units)."""
        noise = self.log_noise.exp()
        return noise + NOISE_FLOOR if self.fitted_mode else noise

    # ------------------------------------------------------------------------------------------------------------ fit

    def fit(self, inputs: torch.Tensor, targets: torch.Tensor) -> FitReport:
        """Condition every seed's GPs on its buffer `inputs (S × N × in)`, `targets (S × N × out)`; the fitted mode
        first takes `config.gp_fit_iters` marginal-likelihood steps from the previous fit's hyperparameters. The
        normalisation is recomputed from these data.

        FitReport: `epochs` = optimiser steps taken, `train_loss` = negative log marginal likelihood per training
        point (normalised units, mean over output dimensions), `val_loss` = NaN (a GP uses the whole buffer).
        Raises ValueError on bad shapes, an empty buffer or non-finite data, ModelDiverged if a kernel matrix cannot
        be factored even with jitter or the hyperparameters become non-finite.
        """
        self.check_fit_data(inputs, targets)
        as64 = dict(device=self.device, dtype=torch.float64)
        x, y = inputs.to(**as64), targets.to(**as64)
        self._posterior = None  # free the previous factor before building the new one
        steps = self._optimise(*self._normalise(x, y)[:2]) if self.fitted_mode else 0
        nll = self._condition(x, y)
        return FitReport(
            epochs=np.full(self.n_seeds, steps),
            train_loss=nll.mean(dim=1).cpu().numpy(),
            val_loss=np.full(self.n_seeds, np.nan),
        )

    # A checkpoint (and a pickle) holds the data the posterior was conditioned on, not the posterior: the Cholesky
    # factors are N × N float64 per kernel (32 MB at a 2000-row buffer), the data a few hundred kB.
    state_attributes = ("log_lengthscale", "log_signal", "log_noise", "jitter", "_data")

    def load_state_dict(self, state: dict) -> None:
        data = state.get("_data")
        if data is not None:
            rows = data[0].shape[1] if isinstance(data, (list, tuple)) and len(data) == 2 and isinstance(
                data[0], torch.Tensor) and data[0].dim() == 3 else 0
            template = [torch.empty(self.n_seeds, rows, d, device=self.device, dtype=torch.float64)
                        for d in (self.in_dim, self.out_dim)]
            check_fits(data, template, "GaussianProcess._data")
        super().load_state_dict(state)
        self._posterior = None
        if self._data is not None:
            self._data = tuple(self._data)
            self._condition(*self._data)  # the same operations on the same numbers: the same posterior

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_posterior": None}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update({"_data": None, **state})  # (a pickle from before 74949b3 holds its posterior instead)
        if self._data is not None:
            self._condition(*self._data)

    def _normalise(self, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, Standardizer,
                                                                     Standardizer, torch.Tensor]:
        """`x`, `y` (float64) in the kernels' units: `(xn, yn, x_scaler, y_scaler, centre)`, with xn centred."""
        if self.fitted_mode or self.config.standardize:
            x_scaler, y_scaler = Standardizer.fit(x), Standardizer.fit(y)
        elif self.config.gp_normalize == "mean_std":
            x_scaler, y_scaler = _global_mean_std(x), _global_mean_std(y)
        else:
            x_scaler, y_scaler = _global_scalar(x), _global_scalar(y)
        xn, yn = x_scaler.encode(x), y_scaler.encode(y)
        # Distances are translation invariant; centring keeps ‖x̃‖² small, so that the matmul form of the squared
        # distance, ‖x‖² + ‖z‖² − 2x·z, loses little to cancellation.
        centre = xn.mean(dim=1, keepdim=True)
        return xn - centre, yn, x_scaler, y_scaler, centre

    def _condition(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Condition every kernel on `x (S × N × in)`, `y (S × N × out)` (float64) under the current
        hyperparameters: sets the posterior, `jitter` and the data kept for pickling; returns the negative log
        marginal likelihood per training point `(S × out)`."""
        xn, yn, x_scaler, y_scaler, centre = self._normalise(x, y)
        n_seeds, n, out, kernels = self.n_seeds, x.shape[1], self.out_dim, self.n_kernels
        weight = math.sqrt(5.0) / self.lengthscale  # (S × K × in): x̃ = x · √5 / ℓ, so r = ‖x̃ − z̃‖
        z = (xn[:, None] * weight[:, :, None]).flatten(0, 1)  # (G × N × in)
        signal, noise = self.signal_variance.flatten(), self.noise_variance.flatten()
        # Each kernel's right-hand sides (G × N × R): all out columns of a shared kernel, one per output's kernel.
        y_cols = yn if self.shared_kernel else yn.transpose(1, 2).reshape(n_seeds * out, n, 1)
        chol, alpha, jitter = _factorise(z, y_cols, signal, noise)
        self.jitter = jitter.view(n_seeds, kernels)
        if (jitter > 0).any():
            if self.shared_kernel:
                bad_seeds = [int(s) for s in (self.jitter[:, 0] > 0).nonzero().flatten()]
                warnings.warn(f"GP kernel matrices needed diagonal jitter (seeds): {bad_seeds}; see model.jitter")
            else:
                bad = [(int(s), int(o)) for s, o in (self.jitter > 0).nonzero()]
                warnings.warn(f"GP kernel matrices needed diagonal jitter (seed, output): {bad}; see model.jitter")

        # α in the data's units with σ_f² folded in: mean = y_shift + Σ_n c(x, z_n) α'_n, c the unit-variance kernel.
        y_std = y_scaler.std.squeeze(1)  # (S × out)
        if self.shared_kernel:  # column o of a seed's α scaled by that seed's σ_f² times output o's target scale
            scale = signal.view(n_seeds, 1, 1) * y_std[:, None]  # (S × 1 × out)
        else:
            scale = (signal * y_std.flatten()).view(n_seeds * out, 1, 1)
        alpha_out = alpha * scale
        self._posterior = {
            "z_aug": _augment_train(z),                                       # (G × in+2 × N) float64
            "alpha": alpha_out.to(self.dtype),                                # (G × N × R)
            "chol": chol,                                                     # (G × N × N) float64
            "query_shift": (x_scaler.mean + x_scaler.std * centre)[:, None],  # (S × 1 × 1 × in) float64
            "query_weight": (weight / x_scaler.std)[:, :, None],              # (S × K × 1 × in) float64
            "y_shift": y_scaler.mean.to(self.dtype),                          # (S × 1 × out)
            "y_var_scale": y_std.square(),                                    # (S × out) float64
            "signal": signal.view(n_seeds, kernels),                          # (S × K) float64
            "noise": noise.view(n_seeds, kernels),                            # (S × K) float64
        }
        self._data = (x, y)
        return _nll_per_point(y_cols, alpha, chol).view(n_seeds, out)

    def _optimise(self, xn: torch.Tensor, yn: torch.Tensor) -> int:
        """`config.gp_fit_iters` Adam steps on every kernel's negative log marginal likelihood (per point; a shared
        kernel's summed over the output dimensions) over a random subset of at most `fit_points` rows per seed;
        updates the log hyperparameters in place. Adam acts elementwise and each kernel's gradient is its own, so
        a seed's result does not depend on the other seeds."""
        n = xn.shape[1]
        m = min(n, self.fit_points)
        if m < n:
            rows = torch.stack([torch.randperm(n, generator=g, device=g.device)[:m] for g in self.generators])
            rows = rows.to(self.device)
            xn = xn.gather(1, rows[..., None].expand(-1, -1, xn.shape[2]))
            yn = yn.gather(1, rows[..., None].expand(-1, -1, yn.shape[2]))
        if self.shared_kernel:  # one kernel matrix per seed, its likelihood summed over the out columns
            x_g, y_g = xn, yn                                                 # (S × M × in), (S × M × out)
        else:
            x_g = xn[:, None].expand(-1, self.out_dim, -1, -1).flatten(0, 1)  # (G × M × in)
            y_g = yn.transpose(1, 2).reshape(-1, m, 1)                       # (G × M × 1)
        params = [p.clone().flatten(0, 1) for p in (self.log_lengthscale, self.log_signal, self.log_noise)]
        optimiser = torch.optim.Adam(params, lr=LEARNING_RATE)
        for _ in range(self.config.gp_fit_iters):
            _, grads = _nll_and_grad(x_g, y_g, *params)
            for p, g in zip(params, grads):
                p.grad = g
            optimiser.step()
            if not all(bool(torch.isfinite(p).all()) for p in params):
                raise ModelDiverged("GP hyperparameters became non-finite during marginal-likelihood optimisation")
        shape = (self.n_seeds, self.n_kernels)
        self.log_lengthscale = params[0].detach().view(*shape, self.in_dim)
        self.log_signal = params[1].detach().view(shape)
        self.log_noise = params[2].detach().view(shape)
        return self.config.gp_fit_iters

    # -------------------------------------------------------------------------------------------------------- predict

    def predict(self, inputs: torch.Tensor, *, variance: bool = True) -> Prediction:
        """Posterior at `inputs (S × B × in)`: mean `(S × B × out)` in the targets' units; with `variance`, the
        latent posterior variance (epistemic) and the noise variance (aleatoric), else both None.

        The mean costs one cross-kernel and one matrix product per kernel (α is cached; a shared kernel's product
        gives all out_dim outputs at once); the variance adds one triangular solve per kernel against the cached
        float64 Cholesky factor (a shared kernel's latent variance is the same for every output, then scaled by
        each output's target scale).
        """
        if self._posterior is None:
            raise RuntimeError("GaussianProcess.predict called before fit(); fit it on a buffer first")
        self.check_queries(inputs)
        s, kernels = self.n_seeds, self.n_kernels
        post = self._posterior
        b, out = inputs.shape[1], self.out_dim
        x = inputs.to(device=self.device, dtype=torch.float64)
        x_scaled = (x[:, None] - post["query_shift"]) * post["query_weight"]  # (S × K × B × in)
        x_aug = _augment_query(x_scaled.flatten(0, 1))                        # (G × B × in+2)
        n, cols = post["alpha"].shape[1], post["alpha"].shape[2]

        mean = torch.empty(s * kernels, b, cols, device=self.device, dtype=self.dtype)  # (G × B × R)
        var = torch.empty(s * kernels, b, device=self.device, dtype=torch.float64) if variance else None
        signal = post["signal"].flatten()
        budget = _BLOCK_ELEMENTS.get(self.device.type, _BLOCK_ELEMENTS["cuda"])
        rows = max(1, min(b, budget // n))  # query rows per cross-kernel block when one GP alone exceeds the budget
        r_max = CROSS_KERNEL_R_MAX if self.shared_kernel else None
        for block in _blocks(s * kernels, b * n, budget):
            for start in range(0, b, rows):
                part = slice(start, start + rows)
                # Squared distances in float64: with lengthscales down to ~1e-3, ‖x̃‖² reaches 1e6 and float32's
                # cancellation in ‖x‖² + ‖z‖² − 2x·z would cost whole units of r² between near neighbours.
                r2 = torch.bmm(x_aug[block, part], post["z_aug"][block])
                corr = _matern52(r2, self.dtype, r_max)  # (g × rows × N), unit signal variance
                mean[block, part] = torch.bmm(corr, post["alpha"][block])
                if var is not None:
                    sf = signal[block, None]
                    v = torch.linalg.solve_triangular(post["chol"][block], corr.transpose(1, 2).double(), upper=False)
                    var[block, part] = (sf - sf.square() * v.square().sum(dim=1)).clamp_min_(0.0)
        # Shared: (S × B × out) as computed; per output: (S·out × B × 1) → (S × B × out).
        mean = (mean.view(s, b, out) if self.shared_kernel else mean.view(s, out, b).transpose(1, 2)) + post["y_shift"]
        if var is None:
            return Prediction(mean=mean, epistemic=None, aleatoric=None)
        scale = post["y_var_scale"]  # (S × out); a shared kernel's one latent variance (S × 1 × B) broadcasts
        epistemic = (var.view(s, kernels, b) * scale[:, :, None]).transpose(1, 2).to(self.dtype)
        aleatoric = (post["noise"] * scale).to(self.dtype)[:, None, :].expand(s, b, out)  # (S × K) · (S × out)
        return Prediction(mean=mean, epistemic=epistemic, aleatoric=aleatoric)


# ---------------------------------------------------------------------------------------------------------- helpers


def _global_scalar(data: torch.Tensor) -> Standardizer:
    """Our normalisation (`max_abs`): `data (S × N × d)` divided by one scalar per seed, its largest |value|
    (1 where the data are all zero), with no shift."""
    scale = data.abs().amax(dim=(1, 2), keepdim=True)
    scale = torch.where(scale > 0, scale, torch.ones_like(scale)).expand(-1, 1, data.shape[2])
    return Standardizer(mean=torch.zeros_like(scale), std=scale)


def _global_mean_std(data: torch.Tensor) -> Standardizer:
    """The authors' normalisation: `data (S × N × d)` shifted by one scalar per seed, the mean of all its N × d
    values, and divided by another, their population standard deviation (numpy's `X.std()`, ddof 0; 1 where it
    is 0)."""
    mean = data.mean(dim=(1, 2), keepdim=True)
    std = data.std(dim=(1, 2), keepdim=True, correction=0)
    std = torch.where(std > 0, std, torch.ones_like(std))
    shape = (-1, 1, data.shape[2])
    return Standardizer(mean=mean.expand(shape), std=std.expand(shape))


def _augment_query(x: torch.Tensor) -> torch.Tensor:
    """`[x, ‖x‖², 1]` `(G × B × d+2)`: times `_augment_train(z)` gives ‖x − z‖² in one batched product."""
    return torch.cat([x, x.square().sum(-1, keepdim=True), torch.ones_like(x[..., :1])], dim=-1)


def _augment_train(z: torch.Tensor) -> torch.Tensor:
    """`[−2z, 1, ‖z‖²]ᵀ` `(G × d+2 × N)`, the partner of `_augment_query`."""
    return torch.cat([-2 * z, torch.ones_like(z[..., :1]), z.square().sum(-1, keepdim=True)], dim=-1).transpose(1, 2)


def _sq_dist(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Squared distances `(G × P × Q)` between rows of `a (G × P × d)` and `b (G × Q × d)`, clamped at 0."""
    return torch.bmm(_augment_query(a), _augment_train(b)).clamp_min_(0.0)


def _matern52(r2: torch.Tensor, dtype: torch.dtype | None = None, r_max: float | None = None) -> torch.Tensor:
    """Unit-variance Matérn-5/2 correlation (1 + r + r²/3) / exp(r), in `dtype` (default r2's), from `r2` = r²
    (consumed: overwritten in place). The squared distances come from a matmul, so tiny negative values from
    rounding are clamped, and with `r_max` r is clamped at it in the same pass (see CROSS_KERNEL_R_MAX). Each
    step is one pass over the block: the square root writes the narrower dtype directly, and dividing by exp(r)
    saves the pass that exp(−r) would spend on the negation (where exp(r) overflows, the quotient is the correct
    0)."""
    r2 = r2.clamp_min_(0.0) if r_max is None else r2.clamp_(0.0, r_max * r_max)
    if dtype is None or dtype == r2.dtype:
        r = r2.sqrt_()
    else:
        r = torch.sqrt(r2, out=torch.empty(r2.shape, dtype=dtype, device=r2.device))
    e = torch.exp(r)
    return torch.addcmul(r, r, r, value=1 / 3).add_(1.0).div_(e)


def _blocks(total: int, per_item: int, budget: int) -> Iterator[slice]:
    """Consecutive slices of `range(total)` holding about `budget // per_item` items each (at least one)."""
    size = max(1, budget // max(per_item, 1))
    for start in range(0, total, size):
        yield slice(start, min(start + size, total))


def _cholesky_with_jitter(k: torch.Tensor, signal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Lower Cholesky factors of the SPD matrices `k (g × N × N)` and the jitter `(g,)` each needed; items that do
    not factor are retried with `JITTERS × signal` added to the diagonal. Raises ModelDiverged past the last."""
    def factor(matrices: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        chol, info = torch.linalg.cholesky_ex(matrices)
        return chol, (info > 0) | ~torch.isfinite(chol).all(dim=-1).all(dim=-1)

    chol, failed = factor(k)
    jitter = torch.zeros(k.shape[0], device=k.device, dtype=k.dtype)
    eye = torch.eye(k.shape[-1], device=k.device, dtype=k.dtype)
    for level in JITTERS:
        bad = failed.nonzero().flatten()
        if bad.numel() == 0:
            break
        jitter[bad] = level * signal[bad]
        chol[bad], failed[bad] = factor(k[bad] + jitter[bad, None, None] * eye)
    if failed.any():
        raise ModelDiverged(
            f"GP kernel matrix could not be factored even with jitter {JITTERS[-1]} × σ_f² "
            f"({int(failed.sum())} of {k.shape[0]} GPs); the data or hyperparameters are degenerate or non-finite"
        )
    return chol, jitter


def _factorise(
    z: torch.Tensor, y: torch.Tensor, signal: torch.Tensor, noise: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Cholesky factors L `(G × N × N)` of K = σ_f² C(z, z) + σ_n² I for scaled inputs `z (G × N × d)`, α = K⁻¹y
    `(G × N × R)` for the R right-hand sides `y (G × N × R)`, and the jitter `(G,)` each GP needed. Built a few
    GPs at a time, solves included (LAPACK gets a column-major copy of its factor), so that the peak is the factors
    plus one block."""
    g, n = z.shape[0], z.shape[1]
    chol = torch.empty(g, n, n, device=z.device, dtype=torch.float64)
    alpha = torch.empty(g, n, y.shape[2], device=z.device, dtype=torch.float64)
    jitter = torch.zeros(g, device=z.device, dtype=torch.float64)
    for block in _blocks(g, n * n, _FIT_BLOCK_ELEMENTS):
        k = _matern52(_sq_dist(z[block], z[block])).mul_(signal[block, None, None])
        k.diagonal(dim1=-2, dim2=-1).add_(noise[block, None])
        chol[block], jitter[block] = _cholesky_with_jitter(k, signal[block])
        del k
        alpha[block] = torch.cholesky_solve(y[block], chol[block])
    return chol, alpha, jitter


def _nll_per_point(y: torch.Tensor, alpha: torch.Tensor, chol: torch.Tensor) -> torch.Tensor:
    """−log p(y_r) / N `(G × R)` of each column y_r of `y`, from `y`, α = K⁻¹y `(G × N × R)` and the Cholesky
    factor of K (the columns share K, so its log-determinant)."""
    n = y.shape[1]
    log_det = 2 * chol.diagonal(dim1=-2, dim2=-1).log().sum(-1)
    return (0.5 * (y * alpha).sum(1) + 0.5 * log_det[:, None] + 0.5 * n * math.log(2 * math.pi)) / n


def _nll_and_grad(
    x: torch.Tensor, y: torch.Tensor, log_ls: torch.Tensor, log_sf: torch.Tensor, log_sn: torch.Tensor
) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
    """Negative log marginal likelihood per point `(G,)` of G kernels on `x (G × M × d)`, summed over the R columns
    of `y (G × M × R)` (independent outputs sharing the kernel), and its analytic gradient with respect to the log
    lengthscales `(G × d)`, log σ_f² `(G,)` and the raw noise `(G,)` (σ_n² = NOISE_FLOOR + exp(raw)).

    With W = R·K⁻¹ − ααᵀ (α = K⁻¹y, M × R; the sum over the columns of each column's K⁻¹ − α_r α_rᵀ),
    ∂nll/∂θ = ½ tr(W ∂K/∂θ) / M, and for the Matérn-5/2 kernel
    ∂K_ij/∂log ℓ_d = σ_f² (5/3)(1 + r)e^{−r} (x̃_id − x̃_jd)² with x̃ = x/ℓ, so with G' = W ⊙ σ_f²(5/3)(1 + r)e^{−r}
    the lengthscale gradient is (G'1)ᵀx̃² − diag(x̃ᵀG'x̃), over M: one matrix product instead of d of them.
    Computed a block of GPs at a time; autograd through the Cholesky would cost several times more time and memory.
    """
    g_total, m = x.shape[0], x.shape[1]
    nll = torch.empty(g_total, dtype=x.dtype, device=x.device)
    grad_ls, grad_sf, grad_sn = torch.empty_like(log_ls), torch.empty_like(log_sf), torch.empty_like(log_sn)
    eye = torch.eye(m, dtype=x.dtype, device=x.device)
    for block in _blocks(g_total, m * m, _FIT_BLOCK_ELEMENTS // 4):
        sf = log_sf[block].exp()[:, None, None]
        noise_raw = log_sn[block].exp()
        xs = x[block] / log_ls[block].exp()[:, None, :]        # x̃ (g × M × d)
        r = _sq_dist(xs, xs).mul_(5.0).sqrt_()
        e = torch.exp(-r)
        k_f = torch.addcmul(r, r, r, value=1 / 3).add_(1.0).mul_(e).mul_(sf)  # σ_f² C
        k = k_f + (NOISE_FLOOR + noise_raw)[:, None, None] * eye
        chol, _ = _cholesky_with_jitter(k, sf.flatten())
        del k
        alpha = torch.cholesky_solve(y[block], chol)
        nll[block] = _nll_per_point(y[block], alpha, chol).sum(-1)
        k_inv = torch.cholesky_inverse(chol)
        if y.shape[2] > 1:
            k_inv.mul_(y.shape[2])
        w = k_inv.sub_(alpha @ alpha.transpose(1, 2))  # W = R·K⁻¹ − ααᵀ
        grad_sf[block] = 0.5 * (w * k_f).sum((1, 2)) / m
        grad_sn[block] = 0.5 * w.diagonal(dim1=-2, dim2=-1).sum(-1) * noise_raw / m
        gw = w.mul_(r.add_(1.0).mul_(e).mul_(sf * (5 / 3)))    # G' (g × M × M), symmetric
        grad_ls[block] = (gw.sum(-1, keepdim=True).transpose(1, 2) @ xs.square()).squeeze(1) - (xs * (gw @ xs)).sum(1)
        grad_ls[block] /= m
    return nll, (grad_ls, grad_sf, grad_sn)
