"""Latent dynamics as a stochastic variational GP (dissertation §3.3.1–3.3.1.1, eq. 3.2–3.8).

Legend (paper symbol -> code):
- x_t (latent state, n_x = 2) -> ``x``; u_t (action, n_a = 2, m/s) -> ``u``; x_hat_t = (x_t, u_t) -> ``[x, u]``;
- GP input (affine-normalised x_hat) -> ``z = ([x, u] - input_shift) / input_scale``;
- output dimension l -> task ``l`` of the ``IndependentMultitaskVariationalStrategy`` (eq. 3.2: outputs are
  conditionally independent given the input), each a GP with constant mean m^l and the ARD squared-exponential
  kernel of eq. 3.3: ``ScaleKernel`` outputscale -> sigma_f_l^2, ``RBFKernel`` lengthscales -> W_l^{-1/2};
- sigma_n_l^2 -> ``likelihood.task_noises[l]`` (``MultitaskGaussianLikelihood``, rank 0, no global noise);
- inducing inputs x_m of eq. 3.7 -> ``variational_strategy.base_variational_strategy.inducing_points``
  (learned); q(x_m) -> a whitened ``CholeskyVariationalDistribution``; ELBO of eq. 3.8 -> ``VariationalELBO``.

The GP predicts the increment x_{t+1} - x_t (``predicts_increment=True``, the default): in a latent space
normalised to unit spread a 0.2 s step moves the state a few hundredths, so the increment is what varies;
a zero-mean-ish increment GP falls back to "hold the state" far from data instead of to the constant mean.
:meth:`LatentSVGP.predict` always returns the distribution of x_{t+1}.
"""

from __future__ import annotations

import gpytorch
import torch
from gpytorch.constraints import GreaterThan
from gpytorch.distributions import MultivariateNormal
from gpytorch.kernels import RBFKernel, ScaleKernel
from gpytorch.likelihoods import MultitaskGaussianLikelihood
from gpytorch.means import ConstantMean
from gpytorch.models import ApproximateGP
from gpytorch.variational import (CholeskyVariationalDistribution, IndependentMultitaskVariationalStrategy,
                                  VariationalStrategy)
from torch import nn

from ._errors import ModelError


class _IndependentSVGP(ApproximateGP):
    """One whitened SVGP per latent dimension, batched over ``[n_x]`` (CONTRACTS.md, models -> planning)."""

    def __init__(self, inducing_points: torch.Tensor) -> None:
        n_x, m, d = inducing_points.shape
        variational = CholeskyVariationalDistribution(m, batch_shape=torch.Size([n_x]))
        base = VariationalStrategy(self, inducing_points, variational, learn_inducing_locations=True)
        super().__init__(IndependentMultitaskVariationalStrategy(base, num_tasks=n_x))
        self.mean_module = ConstantMean(batch_shape=torch.Size([n_x]))
        self.covar_module = ScaleKernel(RBFKernel(ard_num_dims=d, batch_shape=torch.Size([n_x])),
                                        batch_shape=torch.Size([n_x]))

    def forward(self, z: torch.Tensor) -> MultivariateNormal:
        return MultivariateNormal(self.mean_module(z), self.covar_module(z))


def _initialize_variational(model: ApproximateGP) -> None:
    """Initialise q(u) now rather than at the first call (gpytorch does it lazily in ``__call__``), so that a
    loaded state dict, the fused predictor and gpytorch's path all see the same variational parameters.
    Upstream gap: gpytorch has no public "initialise now"; this touches its ``variational_params_initialized``
    flag, in this one place."""
    base = model.variational_strategy.base_variational_strategy
    with torch.no_grad():
        base._variational_distribution.initialize_variational_distribution(base.prior_distribution)  # noqa: SLF001
        base.variational_params_initialized.fill_(1)


class LatentSVGP(nn.Module):
    """SVGP latent dynamics x_{t+1} = f(x_t, u_t) (§3.3.1.1) with the input map and output convention of
    CONTRACTS.md.

    Args:
        n_x: latent size (2, §3.4.3). n_u: action size (2).
        num_inducing: inducing points (100 for the sequential model, §3.4.4; 300 in the static one, §3.4.3).
        predicts_increment: the GP output is x_{t+1} - x_t (default) or x_{t+1}.
        noise_floor: lower bound of each task's noise variance (latent units^2). gpytorch's default 1e-4 is a
            std of 0.01, larger than the noise of a smooth latent trajectory normalised to unit spread.
        inducing_init: ``[M, n_x + n_u]`` initial inducing inputs in GP-input (z) units (default: standard
            normal draws).

    Attributes:
        model: the gpytorch ``ApproximateGP``; likelihood: the ``MultitaskGaussianLikelihood``;
        input_shift, input_scale: float64 ``[n_x + n_u]`` buffers of the affine input map.
    """

    def __init__(self, n_x: int = 2, n_u: int = 2, num_inducing: int = 100, predicts_increment: bool = True,
                 noise_floor: float = 1e-6, inducing_init: torch.Tensor | None = None) -> None:
        super().__init__()
        if n_x < 1 or n_u < 0 or num_inducing < 1:
            raise ModelError(f"n_x >= 1, n_u >= 0, num_inducing >= 1 required, got {n_x}, {n_u}, {num_inducing}",
                             key="latent_gp")
        if not noise_floor > 0:
            raise ModelError(f"must be > 0, got {noise_floor}", key="latent_gp.noise_floor")
        self.n_x, self.n_u, self.num_inducing = int(n_x), int(n_u), int(num_inducing)
        self.predicts_increment = bool(predicts_increment)
        self.noise_floor = float(noise_floor)
        d = self.n_x + self.n_u
        if inducing_init is None:
            inducing_init = torch.randn(num_inducing, d, generator=torch.Generator().manual_seed(0))
        if tuple(inducing_init.shape) != (num_inducing, d):
            raise ModelError(f"inducing_init must be [{num_inducing}, {d}], got {tuple(inducing_init.shape)}",
                             key="latent_gp.inducing_points")
        z = inducing_init.float().unsqueeze(0).expand(self.n_x, -1, -1).clone()
        self.model = _IndependentSVGP(z)
        _initialize_variational(self.model)
        self.likelihood = MultitaskGaussianLikelihood(num_tasks=self.n_x, rank=0, has_global_noise=False,
                                                      noise_constraint=GreaterThan(self.noise_floor))
        self.register_buffer("input_shift", torch.zeros(d, dtype=torch.float64))
        self.register_buffer("input_scale", torch.ones(d, dtype=torch.float64))
        self._cache: dict | None = None
        self._cache_key: tuple | None = None

    # ---- configuration ------------------------------------------------------------------------------------
    def config(self) -> dict:
        """Constructor arguments (stored in checkpoints)."""
        return {"n_x": self.n_x, "n_u": self.n_u, "num_inducing": self.num_inducing,
                "predicts_increment": self.predicts_increment, "noise_floor": self.noise_floor}

    def set_input_normalization(self, shift: torch.Tensor, scale: torch.Tensor) -> None:
        """Set the affine input map from ``[x, u]`` statistics (``[n_x + n_u]`` each; scale > 0)."""
        shift = torch.as_tensor(shift, dtype=torch.float64).reshape(-1)
        scale = torch.as_tensor(scale, dtype=torch.float64).reshape(-1)
        if shift.shape != self.input_shift.shape or scale.shape != self.input_scale.shape or not bool((scale > 0).all()):
            raise ModelError(f"input shift/scale must be [{self.n_x + self.n_u}] with scale > 0", key="latent_gp")
        self.input_shift.copy_(shift)
        self.input_scale.copy_(scale)

    @torch.no_grad()
    def init_hyperparameters(self, z: torch.Tensor, targets: torch.Tensor, noise_fraction: float = 0.05) -> None:
        """Data-driven start: per task, outputscale = Var[target], noise = ``noise_fraction`` Var[target]
        (>= the floor), constant mean = E[target]; ARD lengthscales = the std of each GP input ``z`` ``[N, D]``.
        (gpytorch's defaults, ~0.69 each, are far from latent increments of a few hundredths and take
        thousands of steps to unlearn.)"""
        y = targets.to(self.dtype)
        var = y.var(0).clamp_min(10 * self.noise_floor)
        self.model.covar_module.outputscale = var
        self.model.mean_module.constant.copy_(y.mean(0).reshape(self.model.mean_module.constant.shape))
        self.likelihood.task_noises = (noise_fraction * var).clamp_min(self.noise_floor * 1.01)
        ls = z.to(self.dtype).std(0).clamp_min(1e-3)
        self.model.covar_module.base_kernel.lengthscale = ls.expand(self.n_x, 1, -1).clone()
        self._cache = None

    @property
    def dtype(self) -> torch.dtype:
        return self.model.variational_strategy.base_variational_strategy.inducing_points.dtype

    def double(self) -> LatentSVGP:  # type: ignore[override]
        """Float64 in place (the input map is float64 already); returns ``self``."""
        super().double()
        self._cache = None
        return self

    def float(self) -> LatentSVGP:  # type: ignore[override]
        """Float32 in place, keeping the float64 input map; returns ``self``."""
        super().float()
        self.input_shift.data = self.input_shift.data.double()
        self.input_scale.data = self.input_scale.data.double()
        self._cache = None
        return self

    def train(self, mode: bool = True) -> LatentSVGP:  # type: ignore[override]
        self._cache = None
        return super().train(mode)

    # ---- evaluation ---------------------------------------------------------------------------------------
    def gp_inputs(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """``z = ([x, u] - input_shift) / input_scale`` ``[..., n_x + n_u]`` in the model's dtype."""
        xu = torch.cat([x.to(torch.float64), u.to(torch.float64)], -1)
        return ((xu - self.input_shift) / self.input_scale).to(self.dtype)

    def forward(self, x: torch.Tensor, u: torch.Tensor):
        """The GP's (latent-function) distribution over its output for inputs ``[B, n_x]``, ``[B, n_u]``:
        a ``MultitaskMultivariateNormal`` ``[B, n_x]`` (the increment by default)."""
        return self.model(self.gp_inputs(x, u))

    def targets(self, x: torch.Tensor, x_next: torch.Tensor) -> torch.Tensor:
        """The GP's training targets ``[B, n_x]`` for transitions ``x -> x_next``."""
        y = x_next - x if self.predicts_increment else x_next
        return y.to(self.dtype)

    @torch.no_grad()
    def predict(self, x: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Predictive mean and variance ``[B, n_x]`` each of x_{t+1} given x_t ``[B, n_x]``, u_t ``[B, n_u]``
        (latent-function variance + noise), in the model's dtype.

        A fused closed form of gpytorch's eval-mode whitened SVGP prediction (tested equal to
        :meth:`predict_gpytorch`), cached until the parameters change: mean = m + k_xZ L^-T m_q,
        var = sigma_f^2 + jitter + k_xZ L^-T (S - I) L^-1 k_Zx + sigma_n^2 with L = chol(K_ZZ + jitter I).
        """
        c = self._fused_cache()
        z = self.gp_inputs(x, u)  # [B, D]
        zs = z.unsqueeze(0) / c["ls"]  # [n_x, B, D]
        sq = (zs.pow(2).sum(-1, keepdim=True) - 2 * zs @ c["Zs"].mT + c["Zs2"].unsqueeze(-2)).clamp_min(0)
        k = c["os"].view(-1, 1, 1) * torch.exp(-0.5 * sq)  # [n_x, B, M]
        mean = c["mean"].view(-1, 1) + (k @ c["a"].unsqueeze(-1)).squeeze(-1)  # [n_x, B]
        var = c["prior_var"].view(-1, 1) + ((k @ c["C"]) * k).sum(-1) + c["noise"].view(-1, 1)
        mean, var = mean.mT, var.mT.clamp_min(0)
        if self.predicts_increment:
            mean = mean + x.to(mean.dtype)
        return mean, var

    @torch.no_grad()
    def predict_gpytorch(self, x: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`predict` through gpytorch's own eval-mode path (``likelihood(model(z))``), the reference."""
        was = self.training
        self.model.eval()
        self.likelihood.eval()
        try:
            dist = self.likelihood(self.model(self.gp_inputs(x, u)))
            mean, var = dist.mean, dist.variance
        finally:
            self.model.train(was)
            self.likelihood.train(was)
        if self.predicts_increment:
            mean = mean + x.to(mean.dtype)
        return mean, var

    def _fused_cache(self) -> dict:
        key = tuple((p.data_ptr(), p._version) for p in self.parameters())  # noqa: SLF001 - invalidation
        if self._cache is not None and self._cache_key == key:
            return self._cache
        base = self.model.variational_strategy.base_variational_strategy
        with torch.no_grad():
            kern = self.model.covar_module
            ls = kern.base_kernel.lengthscale  # [n_x, 1, D]
            os = kern.outputscale.reshape(-1)  # [n_x]
            Z = base.inducing_points  # [n_x, M, D]
            Zs = Z / ls
            jitter = float(base.jitter_val)
            dist2 = torch.cdist(Zs, Zs).pow(2)
            Kzz = os.view(-1, 1, 1) * torch.exp(-0.5 * dist2)
            eye = torch.eye(Z.shape[-2], dtype=Z.dtype)
            L = torch.linalg.cholesky(Kzz + jitter * eye)
            vd = base._variational_distribution  # noqa: SLF001 - gpytorch keeps q(u)'s parameters here
            m = vd.variational_mean  # [n_x, M] (whitened)
            Lq = vd.chol_variational_covar.tril()
            S = Lq @ Lq.mT
            a = torch.linalg.solve_triangular(L.mT, m.unsqueeze(-1), upper=True).squeeze(-1)
            Linv = torch.linalg.solve_triangular(L, eye.expand_as(L), upper=False)
            C = Linv.mT @ (S - eye) @ Linv
            self._cache = {"ls": ls, "os": os, "Zs": Zs, "Zs2": Zs.pow(2).sum(-1), "a": a, "C": C,
                           "mean": self.model.mean_module.constant.reshape(-1), "prior_var": os + jitter,
                           "noise": self.likelihood.task_noises.reshape(-1)}
        self._cache_key = key
        return self._cache

    # ---- changes of units ---------------------------------------------------------------------------------
    @torch.no_grad()
    def reparameterized(self, latent_shift: torch.Tensor, latent_scale: torch.Tensor) -> LatentSVGP:
        """The same dynamics in latent units z = (x - latent_shift) / latent_scale (``[n_x]`` each): an exact
        change of units, returned as a new LatentSVGP (the whitened q(u) is unchanged; each task's
        constant mean, outputscale and noise are rescaled, and the input map absorbs the x part)."""
        c = torch.as_tensor(latent_shift, dtype=torch.float64).reshape(self.n_x)
        s = torch.as_tensor(latent_scale, dtype=torch.float64).reshape(self.n_x)
        out = LatentSVGP(**self.config())
        out.to(self.dtype)
        out.load_state_dict(self.state_dict())
        shift, scale = self.input_shift.clone(), self.input_scale.clone()
        shift[: self.n_x] = (shift[: self.n_x] - c) / s
        scale[: self.n_x] = scale[: self.n_x] / s
        out.input_shift.copy_(shift)
        out.input_scale.copy_(scale)
        dt = self.dtype
        s_t, c_t = s.to(dt), c.to(dt)
        mean = out.model.mean_module.constant  # [n_x] (one constant per task)
        const = mean.data.reshape(self.n_x)
        const = const / s_t if self.predicts_increment else (const - c_t) / s_t
        mean.data.copy_(const.reshape(mean.shape))
        kern = out.model.covar_module
        kern.outputscale = (kern.outputscale.reshape(self.n_x) / s_t.pow(2)).reshape(kern.outputscale.shape)
        noise = out.likelihood.task_noises.reshape(self.n_x) / s_t.pow(2)
        out.likelihood.task_noises = noise.clamp_min(self.noise_floor * 1.0001)
        out._cache = None
        return out
