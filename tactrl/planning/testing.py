"""Reference latent systems and SVGP builders for testing planners (like ``numpy.testing``).

``PolarLatentSystem`` is a known latent system with the cable world's kinematics (dissertation §3.4.1):
the gripper at distance d from the anchor and angle α moves with planar velocity u (m/s), so

    d'  = cos α · u_x + sin α · u_y,     α' = (−sin α · u_x + cos α · u_y) / d,

integrated over one 0.2 s control step, observed in normalised latent units
x = ((d − d_c) / d_s, (α − α_c) / α_s) (the §3.4.5 per-model normalisation) with additive Gaussian noise.
A GP fitted to its transitions stands in for the trained latent SVGP until one is plugged in; the true
step lets a closed loop measure real success.

``make_svgp`` builds the CONTRACTS.md layout (``IndependentMultitaskVariationalStrategy`` over a whitened
``VariationalStrategy``, ``ConstantMean``, ``ScaleKernel(RBFKernel(ard))``, ``MultitaskGaussianLikelihood
(rank=0)``) with random or given parameters; ``fit_svgp`` trains one by the ELBO (gpytorch's own).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gpytorch
import numpy as np
import torch

from ._export import per_point

__all__ = ["ContractSVGP", "PolarLatentSystem", "SyntheticLatentGP", "fit_latent_gp", "fit_svgp", "make_svgp"]


@dataclass
class PolarLatentSystem:
    """Cable-like polar kinematics in normalised latent units (see the module docstring).

    Workspace (m, rad) and step follow ``CableWorldParams`` defaults: d in [0.20, 0.32], α in ±60°, 0.2 s.
    """

    d_min_m: float = 0.20
    d_max_m: float = 0.32
    alpha_min_rad: float = -math.pi / 3
    alpha_max_rad: float = math.pi / 3
    step_s: float = 0.2
    max_speed_m_per_s: float = 0.05
    noise_std: float = 0.01  # latent units, per step (variance 1e-4: gpytorch's default noise floor)
    substeps: int = 10

    n_x: int = 2
    n_u: int = 2

    @property
    def centre(self) -> np.ndarray:
        return np.array([(self.d_min_m + self.d_max_m) / 2, (self.alpha_min_rad + self.alpha_max_rad) / 2])

    @property
    def half_range(self) -> np.ndarray:
        return np.array([(self.d_max_m - self.d_min_m) / 2, (self.alpha_max_rad - self.alpha_min_rad) / 2])

    def to_latent(self, polar: np.ndarray) -> np.ndarray:
        """(d [m], α [rad]) [..., 2] -> latent [..., 2] in [-1, 1] over the workspace."""
        return (np.asarray(polar, dtype=np.float64) - self.centre) / self.half_range

    def to_polar(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=np.float64) * self.half_range + self.centre

    def step_mean(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Noise-free step of latents x [B, 2] under velocities u [B, 2] (m/s), clipped to the speed disc and
        the workspace as CableEnv does."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        u = np.atleast_2d(np.asarray(u, dtype=np.float64))
        speed = np.linalg.norm(u, axis=-1, keepdims=True)
        u = np.where(speed > self.max_speed_m_per_s, u * self.max_speed_m_per_s / np.maximum(speed, 1e-300), u)
        d, a = self.to_polar(x).T
        dt = self.step_s / self.substeps
        for _ in range(self.substeps):
            c, s = np.cos(a), np.sin(a)
            d, a = d + dt * (c * u[:, 0] + s * u[:, 1]), a + dt * (-s * u[:, 0] + c * u[:, 1]) / d
            d = np.clip(d, self.d_min_m, self.d_max_m)
            a = np.clip(a, self.alpha_min_rad, self.alpha_max_rad)
        return self.to_latent(np.stack([d, a], axis=-1))

    def step(self, x: np.ndarray, u: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        mean = self.step_mean(x, u)
        return mean + rng.normal(scale=self.noise_std, size=mean.shape)

    def sample_transitions(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """n random transitions: latents uniform over the workspace, velocities uniform in the speed disc.
        Returns (x [n, 2], u [n, 2] m/s, x_next [n, 2])."""
        x = rng.uniform(-1, 1, size=(n, 2))
        r = self.max_speed_m_per_s * np.sqrt(rng.uniform(size=n))
        th = rng.uniform(0, 2 * np.pi, size=n)
        u = np.stack([r * np.cos(th), r * np.sin(th)], axis=-1)
        return x, u, self.step(x, u, rng)

    def random_pairs(self, n: int, rng: np.random.Generator, min_distance: float = 0.5, inset: float = 0.85
                     ) -> tuple[np.ndarray, np.ndarray]:
        """n (start, goal) latent pairs inside the (inset) workspace, at least ``min_distance`` apart."""
        starts, goals = [], []
        while len(starts) < n:
            s, g = rng.uniform(-inset, inset, size=(2, 2))
            if np.linalg.norm(s - g) >= min_distance:
                starts.append(s)
                goals.append(g)
        return np.array(starts), np.array(goals)


class ContractSVGP(gpytorch.models.ApproximateGP):
    """The CONTRACTS.md latent-dynamics layout: one independent GP per output (batch ``[n_out]``)."""

    def __init__(self, inducing_points: torch.Tensor, batch: torch.Size, n_in: int, *, ard: bool = True,
                 mean: str = "constant", multitask: bool = True, n_out: int = 1) -> None:
        m = int(inducing_points.shape[-2])
        q = gpytorch.variational.CholeskyVariationalDistribution(m, batch_shape=batch)
        vs = gpytorch.variational.VariationalStrategy(self, inducing_points, q, learn_inducing_locations=True)
        if multitask:
            vs = gpytorch.variational.IndependentMultitaskVariationalStrategy(vs, num_tasks=n_out)
        super().__init__(vs)
        self.mean_module = (gpytorch.means.ConstantMean(batch_shape=batch) if mean == "constant"
                            else gpytorch.means.ZeroMean(batch_shape=batch))
        self.covar_module = gpytorch.kernels.ScaleKernel(
            gpytorch.kernels.RBFKernel(ard_num_dims=n_in if ard else None, batch_shape=batch), batch_shape=batch)

    def forward(self, x: torch.Tensor) -> gpytorch.distributions.MultivariateNormal:
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


def make_svgp(n_in: int, n_out: int, num_inducing: int, *, ard: bool = True, mean: str = "constant",
              multitask: bool = True, seed: int = 0, dtype: Any = None, inducing_points: Any = None,
              lengthscale: Any = None, outputscale: Any = None, noise: Any = None,
              randomize_variational: bool = True) -> tuple[Any, Any]:
    """A gpytorch SVGP in the CONTRACTS.md layout, parameters random (seeded) unless given.

    Returns ``(model, likelihood)``, both in eval mode, variational parameters initialised. With
    ``multitask=False`` and ``n_out == 1`` the strategy is a plain (unbatched) ``VariationalStrategy`` with a
    ``GaussianLikelihood``.
    """
    dtype = dtype or torch.float64
    g = torch.Generator().manual_seed(seed)
    batch = torch.Size([n_out]) if (multitask or n_out > 1) else torch.Size([])
    if inducing_points is None:
        inducing_points = torch.rand(*batch, num_inducing, n_in, generator=g, dtype=dtype) * 4 - 2
    Z = torch.as_tensor(inducing_points, dtype=dtype).reshape(*batch, num_inducing, n_in).clone()

    model = ContractSVGP(Z, batch, n_in, ard=ard, mean=mean, multitask=multitask, n_out=n_out).to(dtype)
    if multitask:
        likelihood = gpytorch.likelihoods.MultitaskGaussianLikelihood(num_tasks=n_out, rank=0,
                                                                     has_global_noise=False).to(dtype)
    else:
        likelihood = gpytorch.likelihoods.GaussianLikelihood(batch_shape=batch).to(dtype)
    model.train()
    model(torch.zeros(1, n_in, dtype=dtype))  # gpytorch initialises q(u) at the first call
    base = model.variational_strategy
    base = getattr(base, "base_variational_strategy", base)
    with torch.no_grad():
        k = n_in if ard else 1
        ls = (torch.as_tensor(lengthscale, dtype=dtype) if lengthscale is not None
              else 0.5 + 1.5 * torch.rand(*batch, 1, k, generator=g, dtype=dtype))
        model.covar_module.base_kernel.lengthscale = ls.reshape(*batch, 1, k)
        os_ = (torch.as_tensor(outputscale, dtype=dtype) if outputscale is not None
               else 0.2 + torch.rand(batch or (1,), generator=g, dtype=dtype))
        model.covar_module.outputscale = os_.reshape(batch)
        if mean == "constant":
            model.mean_module.constant.copy_(torch.randn(model.mean_module.constant.shape, generator=g, dtype=dtype))
        nz = (torch.as_tensor(noise, dtype=dtype) if noise is not None
              else 1e-3 + 1e-2 * torch.rand(n_out, generator=g, dtype=dtype))
        if multitask:
            likelihood.task_noises = nz.reshape(n_out)
        else:
            likelihood.noise = nz.reshape(*batch, 1)
        if randomize_variational:
            qd = base._variational_distribution  # gpytorch exposes q(u)'s parameters only here
            qd.variational_mean.copy_(torch.randn(qd.variational_mean.shape, generator=g, dtype=dtype))
            A = 0.3 * torch.randn(*batch, num_inducing, num_inducing, generator=g, dtype=dtype) / math.sqrt(num_inducing)
            S = 0.05 * torch.eye(num_inducing, dtype=dtype) + A @ A.mT
            qd.chol_variational_covar.copy_(torch.linalg.cholesky(S))
    model.train()
    model(torch.zeros(1, n_in, dtype=dtype))  # a train-mode call clears gpytorch's cached q(u)
    model.eval()
    likelihood.eval()
    return model, likelihood


def fit_svgp(z: Any, y: Any, num_inducing: int, *, iterations: int = 300, lr: float = 0.05, seed: int = 0,
             batch_size: int | None = None) -> tuple[Any, Any]:
    """Train a CONTRACTS.md-layout SVGP on inputs z [n, n_in] -> targets y [n, n_out] (float64) by the ELBO
    (Adam, full batch unless ``batch_size``). Inducing points start at a random subset of z."""
    z = torch.as_tensor(np.asarray(z), dtype=torch.float64)
    y = torch.as_tensor(np.asarray(y), dtype=torch.float64)
    n, n_in = z.shape
    n_out = y.shape[1]
    gen = torch.Generator().manual_seed(seed)
    idx = torch.randperm(n, generator=gen)[:num_inducing]
    Z = z[idx].unsqueeze(0).expand(n_out, -1, -1).clone()
    model, likelihood = make_svgp(n_in, n_out, num_inducing, seed=seed, inducing_points=Z,
                                  lengthscale=torch.ones(n_out, 1, n_in), outputscale=y.var(0).clamp_min(1e-4),
                                  noise=(1e-2 * y.var(0)).clamp_min(2e-4),
                                  randomize_variational=False)
    with torch.no_grad():
        model.mean_module.constant.copy_(y.mean(0))
    model.train()
    likelihood.train()
    mll = gpytorch.mlls.VariationalELBO(likelihood, model, num_data=n)
    opt = torch.optim.Adam([*model.parameters(), *likelihood.parameters()], lr=lr)
    bs = batch_size or n
    for _ in range(iterations):
        perm = torch.randperm(n, generator=gen) if bs < n else torch.arange(n)
        for start in range(0, n, bs):
            b = perm[start:start + bs]
            opt.zero_grad()
            loss = -mll(model(z[b]), y[b])
            loss.backward()
            opt.step()
    model.train()
    model(z[:1])
    model.eval()
    likelihood.eval()
    return model, likelihood


@dataclass
class SyntheticLatentGP:
    """A latent SVGP with the attributes of ``tactrl.models.LatentSVGP`` (CONTRACTS.md), fitted to a known
    system: ``model``, ``likelihood``, ``input_shift``, ``input_scale`` [n_x + n_u], ``predicts_increment``."""

    model: Any
    likelihood: Any
    input_shift: np.ndarray
    input_scale: np.ndarray
    predicts_increment: bool = True

    def predict(self, x: Any, u: Any) -> tuple[np.ndarray, np.ndarray]:
        """(x [B, n_x], u [B, n_u]) -> (mean [B, n_x], var [B, n_x]) of x_{t+1} (latent + noise)."""
        import torch

        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        u = np.atleast_2d(np.asarray(u, dtype=np.float64))
        z = (np.concatenate([x, u], axis=-1) - self.input_shift) / self.input_scale
        with torch.no_grad():
            out = self.likelihood(self.model(torch.as_tensor(z)))
        mean = per_point(self.model, out.mean)
        return (x + mean if self.predicts_increment else mean), per_point(self.model, out.variance)


def fit_latent_gp(system: PolarLatentSystem, *, transitions: int = 1500, num_inducing: int = 100,
                  iterations: int = 300, seed: int = 0) -> SyntheticLatentGP:
    """Fit a latent SVGP (increments, inputs scaled to unit range) to transitions of ``system``."""
    rng = np.random.default_rng(seed)
    x, u, x_next = system.sample_transitions(transitions, rng)
    shift = np.zeros(system.n_x + system.n_u)
    scale = np.concatenate([np.ones(system.n_x), np.full(system.n_u, system.max_speed_m_per_s)])
    z = (np.concatenate([x, u], axis=-1) - shift) / scale
    model, likelihood = fit_svgp(z, x_next - x, num_inducing, iterations=iterations, seed=seed)
    return SyntheticLatentGP(model, likelihood, shift, scale, predicts_increment=True)
