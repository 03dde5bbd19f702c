"""LatentSVGP against closed forms: the exact GP (eq. 3.5), gpytorch's own predictive path, unit changes."""

from __future__ import annotations

import gpytorch
import pytest
import torch

from tactrl.models import LatentSVGP
from tactrl.models._svgp import _IndependentSVGP

LS = torch.tensor([[0.8, 1.3, 0.6, 1.1], [1.2, 0.7, 1.5, 0.9]], dtype=torch.float64)  # per task, per input dim
OS = torch.tensor([0.5, 1.7], dtype=torch.float64)
NOISE = torch.tensor([0.01, 0.03], dtype=torch.float64)
MEAN = torch.tensor([0.2, -0.4], dtype=torch.float64)


def _kernel(a: torch.Tensor, b: torch.Tensor, task: int) -> torch.Tensor:
    d = (a[:, None, :] - b[None, :, :]) / LS[task]
    return OS[task] * torch.exp(-0.5 * d.pow(2).sum(-1))


def _exact_gp(z: torch.Tensor, y: torch.Tensor, zs: torch.Tensor):
    """Eq. 3.5a/b per output dimension (plus the noise, as a predictive for y), constant mean m^l."""
    means, vars_ = [], []
    for l in range(2):
        k = _kernel(z, z, l) + NOISE[l] * torch.eye(z.shape[0], dtype=torch.float64)
        ks = _kernel(zs, z, l)
        alpha = torch.linalg.solve(k, y[:, l] - MEAN[l])
        means.append(MEAN[l] + ks @ alpha)
        vars_.append(OS[l] - (ks * torch.linalg.solve(k, ks.T).T).sum(-1) + NOISE[l])
    return torch.stack(means, -1), torch.stack(vars_, -1)


def _set_hypers(gp: LatentSVGP) -> None:
    with torch.no_grad():
        gp.model.covar_module.base_kernel.lengthscale = LS.unsqueeze(1)
        gp.model.covar_module.outputscale = OS
        gp.model.mean_module.constant.copy_(MEAN)
        gp.likelihood.task_noises = NOISE


def _optimal_q(gp: LatentSVGP, z: torch.Tensor, y: torch.Tensor) -> None:
    """Whitened q(u) = the exact posterior of f at the inducing inputs (= training inputs): m = L^-1 mu_u,
    S = L^-1 Sigma_u L^-T with L = chol(K_ZZ + jitter)."""
    base = gp.model.variational_strategy.base_variational_strategy
    vd = base._variational_distribution
    jitter = float(base.jitter_val)
    eye = torch.eye(z.shape[0], dtype=torch.float64)
    with torch.no_grad():
        for l in range(2):
            k = _kernel(z, z, l)
            a = torch.linalg.solve(k + NOISE[l] * eye, k)
            mu = a.T @ (y[:, l] - MEAN[l])
            cov = k - k @ a
            lk = torch.linalg.cholesky(k + jitter * eye)
            m = torch.linalg.solve_triangular(lk, mu.unsqueeze(-1), upper=False).squeeze(-1)
            li = torch.linalg.solve_triangular(lk, eye, upper=False)
            s = li @ cov @ li.T
            vd.variational_mean[l] = m
            vd.chol_variational_covar[l] = torch.linalg.cholesky(0.5 * (s + s.T) + 1e-10 * eye)


def _data(n=24, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, 2, generator=g, dtype=torch.float64)
    u = 0.03 * torch.randn(n, 2, generator=g, dtype=torch.float64)
    x_next = x + torch.stack([torch.sin(x[:, 0]) * 0.1 + u[:, 0], 0.2 * x[:, 1] * u[:, 1] / 0.03], -1) * 0.5
    x_next = x_next + 0.05 * torch.randn(n, 2, generator=g, dtype=torch.float64)
    return x, u, x_next


def test_svgp_with_optimal_q_matches_the_exact_gp():
    """With inducing points at the training inputs and q(u) at its optimum, the SVGP posterior is the exact
    GP posterior of eq. 3.5; only gpytorch's 1e-6 float64 Cholesky jitter separates them (tolerance 1e-4,
    against predictive stds of ~0.1-1)."""
    x, u, x_next = _data()
    shift = torch.tensor([0.1, -0.2, 0.0, 0.0], dtype=torch.float64)
    scale = torch.tensor([1.5, 0.8, 0.03, 0.03], dtype=torch.float64)
    z = (torch.cat([x, u], -1) - shift) / scale
    gp = LatentSVGP(2, 2, num_inducing=z.shape[0], inducing_init=z.float()).double()
    with torch.no_grad():
        gp.model.variational_strategy.base_variational_strategy.inducing_points.copy_(z.expand(2, -1, -1))
    gp.set_input_normalization(shift, scale)
    _set_hypers(gp)
    _optimal_q(gp, z, x_next - x)
    gp.eval()
    xs, us, _ = _data(10, seed=1)
    zs = (torch.cat([xs, us], -1) - shift) / scale
    ref_mean, ref_var = _exact_gp(z, x_next - x, zs)
    mean, var = gp.predict(xs, us)
    assert torch.allclose(mean - xs, ref_mean, atol=1e-4), (mean - xs - ref_mean).abs().max()
    assert torch.allclose(var, ref_var, atol=1e-4), (var - ref_var).abs().max()
    # gpytorch's own eval path agrees with the fused one to round-off
    m2, v2 = gp.predict_gpytorch(xs, us)
    assert torch.allclose(mean, m2, atol=1e-10) and torch.allclose(var, v2, atol=1e-10)


def test_the_exact_posterior_is_a_stationary_point_of_the_training_elbo():
    """The ELBO (eq. 3.8) the training stages maximise is maximised by the exact posterior when Z = X: its
    gradient in q's parameters vanishes there (relative to a perturbed q, >= 1000x smaller)."""
    x, u, x_next = _data()
    z = torch.cat([x, u], -1)
    gp = LatentSVGP(2, 2, num_inducing=z.shape[0], inducing_init=z.float()).double()
    with torch.no_grad():
        gp.model.variational_strategy.base_variational_strategy.inducing_points.copy_(z.expand(2, -1, -1))
    _set_hypers(gp)
    _optimal_q(gp, z, x_next - x)
    vd = gp.model.variational_strategy.base_variational_strategy._variational_distribution
    mll = gpytorch.mlls.VariationalELBO(gp.likelihood, gp.model, num_data=z.shape[0])
    y = gp.targets(x, x_next)

    def grad_norm() -> float:
        gp.zero_grad()
        (-mll(gp(x, u), y)).backward()
        return float(torch.cat([vd.variational_mean.grad.reshape(-1), vd.chol_variational_covar.grad.tril().reshape(-1)]).norm())

    at_opt = grad_norm()
    with torch.no_grad():
        vd.variational_mean.add_(0.05)
    assert at_opt < 1e-3 * grad_norm()


def test_fused_prediction_equals_gpytorch_on_random_parameters():
    torch.manual_seed(3)
    gp = LatentSVGP(2, 2, 50).double()
    with torch.no_grad():
        vd = gp.model.variational_strategy.base_variational_strategy._variational_distribution
        vd.variational_mean.normal_()
        vd.chol_variational_covar.mul_(0.4)
        gp.model.covar_module.base_kernel.lengthscale = torch.rand(2, 1, 4, dtype=torch.float64) + 0.5
    gp.set_input_normalization(torch.zeros(4), torch.tensor([1.0, 1.0, 0.03, 0.03]))
    gp.eval()
    x, u = torch.randn(33, 2, dtype=torch.float64), 0.03 * torch.randn(33, 2, dtype=torch.float64)
    m1, v1 = gp.predict(x, u)
    m2, v2 = gp.predict_gpytorch(x, u)
    assert torch.allclose(m1, m2, atol=1e-10) and torch.allclose(v1, v2, atol=1e-10)
    # the cache follows parameter changes
    with torch.no_grad():
        gp.model.mean_module.constant.add_(1.0)
    assert torch.allclose(gp.predict(x, u)[0], m1 + 1.0, atol=1e-10)


def test_change_of_latent_units_is_exact_up_to_jitter():
    torch.manual_seed(1)
    gp = LatentSVGP(2, 2, 30).double()
    with torch.no_grad():
        gp.model.variational_strategy.base_variational_strategy._variational_distribution.variational_mean.normal_()
    gp.set_input_normalization(torch.tensor([0.1, 0.2, 0, 0]), torch.tensor([0.5, 2.0, 0.03, 0.03]))
    gp.eval()
    c, s = torch.tensor([0.5, -1.0], dtype=torch.float64), torch.tensor([2.0, 3.0], dtype=torch.float64)
    gz = gp.reparameterized(c, s).eval()
    x, u = torch.randn(20, 2, dtype=torch.float64), 0.03 * torch.randn(20, 2, dtype=torch.float64)
    m, v = gp.predict(x, u)
    mz, vz = gz.predict((x - c) / s, u)
    # the 1e-6 jitter is not rescaled with the outputscale: errors ~1e-6 relative to the signal
    assert torch.allclose(mz * s + c, m, atol=1e-3) and torch.allclose(vz * s**2, v, rtol=1e-3, atol=1e-5)


def test_contract_structure_and_float64_path():
    gp = LatentSVGP(2, 2, 100)
    vs = gp.model.variational_strategy
    assert isinstance(gp.model, _IndependentSVGP) and isinstance(gp.model, gpytorch.models.ApproximateGP)
    assert isinstance(vs, gpytorch.variational.IndependentMultitaskVariationalStrategy)
    base = vs.base_variational_strategy
    assert isinstance(base, gpytorch.variational.VariationalStrategy) and base.inducing_points.shape == (2, 100, 4)
    assert base.inducing_points.requires_grad  # learned inducing locations
    assert isinstance(gp.likelihood, gpytorch.likelihoods.MultitaskGaussianLikelihood)
    assert gp.likelihood.rank == 0 and not gp.likelihood.has_global_noise
    assert gp.model.covar_module.base_kernel.ard_num_dims == 4
    assert gp.input_shift.dtype == gp.input_scale.dtype == torch.float64
    gp.double()
    assert gp.dtype == torch.float64 and gp.input_shift.dtype == torch.float64
    assert float(gp.model.variational_strategy.base_variational_strategy.jitter_val) == pytest.approx(1e-6)
    mean, var = gp.eval().predict(torch.zeros(3, 2), torch.zeros(3, 2))
    assert mean.dtype == torch.float64 and mean.shape == var.shape == (3, 2) and bool((var > 0).all())
